"""`ego_pose soak`: the whole graph on a looped recording for minutes, and what it costs.

The estimator's four nodes run as in `ego_pose run`, fed by bag_player with ``loop`` (each
pass moved on in time, nodes/bag_player.py), for ``minutes``. Every ``SAMPLE_S`` the soak
reads each node's resident memory (Linux /proc) and the physics node's reset counts; it
stamps the arrival of each image and of each node's per-frame output (the head pose of
camera_vio_node, the kinematic pose of kinematic_node, the simulated pose of
physics_policy_node; object_pose_node publishes only when it sees a marker, so it has no
per-frame latency). Reported, per node: memory at the start and the end of playback and its
slope (MB per minute, least squares over the samples after the first ``WARMUP_S``), CPU
seconds, the frames it put out (where a frame was lost between nodes) and the latency from
an image's arrival to the node's output for it (p50, p95, p99); per minute: frames in and out, drops, end-to-end latency, fall and fail-safe resets.
A drop is an image that got no estimate although a later image did.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ego_pose_ros import graph as G
from ego_pose_ros import recording as rec
from ego_pose_ros.evaluation.run import default_bag
from ego_pose_ros.launcher import Graph, RunError, next_domain
from ego_pose_ros.ros import qos
from ego_pose_ros.ros.watch import StageWatch

SAMPLE_S = 2.0
WARMUP_S = 30.0


def rss_mb(pid: int) -> float | None:
    """Resident memory of a process (MB), or None when it is gone (or not Linux)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return None


def percentiles(values) -> dict | None:
    v = np.asarray(list(values), float)
    if not v.size:
        return None
    p50, p95, p99 = np.percentile(v, [50, 95, 99])
    return {"p50": round(float(p50), 2), "p95": round(float(p95), 2),
            "p99": round(float(p99), 2), "max": round(float(v.max()), 2)}


def slope_per_min(t_s: np.ndarray, mb: np.ndarray) -> float | None:
    if len(t_s) < 3 or np.ptp(t_s) <= 0:
        return None
    return float(np.polyfit(t_s / 60.0, mb, 1)[0])


def soak(minutes: float, rate: float = 1.0, bag: str | Path | None = None,
         out: str | Path = "out/soak", policy: str | None = None, log=print,
         best_effort: bool = False) -> dict:
    """Run the graph on ``bag`` (default: the shipped sample) in a loop for ``minutes`` at
    ``rate`` (1.0: real time); the report described above. ``best_effort``: the camera and
    VIO reach camera_vio_node best effort, as from a live driver (the replay's reliable link
    otherwise), so that an input faster than the graph is dropped, not queued; camera_vio
    counts the frames that never reached it (``missing``)."""
    if minutes <= 0 or rate <= 0:
        raise RunError(f"expected minutes > 0 and rate > 0, found {minutes} and {rate}")
    bag = Path(bag) if bag else default_bag()
    rec.list_topics(bag)  # a RecordingError names what is wrong with it
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    domain = next_domain()
    graph = Graph(domain, out)
    # every image the reliable replay sends is counted; best effort, those that reach here
    watch = StageWatch(domain, image_qos=qos.SENSOR if best_effort else qos.REPLAY_SENSOR)
    *nodes, play = G.graph(bag, policy, rate)
    play = G.NodeSpec(play.name, {**play.parameters, "loop": True,
                                  "reliable_sensors": not best_effort}, play.remappings)
    nodes = [G.NodeSpec(n.name, {**n.parameters, "reliable_input": False}, n.remappings)
             if best_effort and n.name == "camera_vio_node" else n for n in nodes]
    samples: dict[str, list[tuple[float, float]]] = {}
    resets: list[tuple[float, int, int]] = []
    try:
        for spec in nodes:
            graph.start(spec.name, *spec.ros_args())
        missing = watch.wait_for(publishers={"ego/pose/joint_states": 1},
                                 subscribers={"ego/head/pose": 2,
                                              "ego/kinematic/joint_states": 1},
                                 timeout=90.0, alive=lambda: not graph.dead())
        if missing:
            raise RunError(f"the graph did not come up: {missing}; logs in {out}")
        cpu0 = graph.cpu_seconds()
        graph.start(play.name, *play.ros_args())
        t0 = time.monotonic()
        end = t0 + 60.0 * minutes
        next_log = t0 + 60.0
        while time.monotonic() < end:
            watch.spin(SAMPLE_S)
            now = time.monotonic() - t0
            for name, proc in graph.procs.items():
                mb = rss_mb(proc.pid)
                if mb is not None:
                    samples.setdefault(name, []).append((now, mb))
            phys = watch.diagnostics.get("physics_policy_node", {})
            resets.append((now, int(phys.get("fall_resets", 0)),
                           int(phys.get("failsafe_resets", 0))))
            if dead := graph.dead():
                raise RunError(f"{dead} stopped during the soak; logs in {out}")
            if time.monotonic() >= next_log:
                next_log += 60.0
                log(f"  {now / 60:.1f} min: {len(watch.inputs)} frames in, "
                    f"{len(watch.outputs)} out")
        cpu = {n: round(t - cpu0.get(n, 0.0), 1) for n, t in graph.cpu_seconds().items()}
        watch.spin(SAMPLE_S)  # the last diagnostics
        camera = dict(watch.diagnostics.get("camera_vio_node", {}))
    finally:
        codes = graph.stop_all()
        watch.close()
    report = _report(minutes, rate, bag, t0, watch, samples, resets, cpu, codes)
    return {**report, "best_effort": best_effort,
            "camera_missing": int(camera.get("missing", 0))}


def _report(minutes, rate, bag, t0, watch, samples, resets, cpu, codes) -> dict:
    inputs, outputs = watch.inputs, watch.outputs
    last_out = max(outputs) if outputs else None
    dropped = [s for s in inputs if s not in outputs and last_out is not None and s < last_out]
    stage_arrivals = {**watch.stages, "physics_policy_node": outputs}
    nodes = {}
    for name, series in sorted(samples.items()):
        t = np.array([a for a, _ in series])
        mb = np.array([b for _, b in series])
        steady = t >= min(WARMUP_S, 0.2 * t.max())
        arrivals = stage_arrivals.get(name)
        latency = (percentiles((arrivals[s] - inputs[s]) * 1000.0 for s in arrivals
                               if s in inputs) if arrivals is not None else None)
        nodes[name] = {"rss_start_mb": round(float(mb[0]), 1),
                       "rss_end_mb": round(float(mb[-1]), 1),
                       "rss_slope_mb_per_min": (None if (k := slope_per_min(
                           t[steady], mb[steady])) is None else round(k, 3)),
                       "cpu_s": cpu.get(name), "latency_ms": latency,
                       "frames_out": None if arrivals is None else len(arrivals),
                       "exit_code": codes.get(name)}
    per_minute = []
    for m in range(int(np.ceil(minutes))):
        lo, hi = t0 + 60.0 * m, t0 + 60.0 * (m + 1)
        came = [s for s, w in inputs.items() if lo <= w < hi]
        went = [s for s, w in outputs.items() if lo <= w < hi]
        r_in = [r for r in resets if 60.0 * m <= r[0] < 60.0 * (m + 1)]
        before = [r for r in resets if r[0] < 60.0 * m]
        f0, s0 = (before[-1][1], before[-1][2]) if before else (0, 0)
        per_minute.append({
            "minute": m + 1, "frames_in": len(came), "frames_out": len(went),
            "drops": sum(1 for s in came if s in dropped),
            "latency_ms": percentiles((outputs[s] - inputs[s]) * 1000.0 for s in went
                                      if s in inputs),
            "fall_resets": (r_in[-1][1] - f0) if r_in else 0,
            "failsafe_resets": (r_in[-1][2] - s0) if r_in else 0})
    return {"bag": str(bag), "minutes": minutes, "rate": rate, "frames_in": len(inputs),
            "frames_out": len(outputs), "drops": len(dropped),
            "latency_ms": percentiles((outputs[s] - inputs[s]) * 1000.0 for s in outputs
                                      if s in inputs),
            "nodes": nodes, "per_minute": per_minute}


def format_soak(r: dict) -> str:
    lat = r["latency_ms"] or {}
    link = "best effort" if r.get("best_effort") else "reliable"
    lines = [f"soak: {r['bag']} looped for {r['minutes']} min at rate {r['rate']} ({link} "
             f"input): {r['frames_in']} frames in, {r['frames_out']} out, {r['drops']} "
             f"dropped, {r.get('camera_missing', 0)} that camera_vio_node never got; "
             f"image to estimate p50 {lat.get('p50')} / p95 {lat.get('p95')} / p99 "
             f"{lat.get('p99')} ms",
             f"{'node':22s} {'RSS start MB':>12s} {'end MB':>8s} {'MB/min':>8s} {'CPU s':>7s} "
             f"{'frames':>7s} {'p50 ms':>7s} {'p95 ms':>7s} {'p99 ms':>7s}"]
    for name, n in r["nodes"].items():
        la = n["latency_ms"] or {}
        slope = n["rss_slope_mb_per_min"]
        lines.append(f"{name:22s} {n['rss_start_mb']:12.1f} {n['rss_end_mb']:8.1f} "
                     f"{'-' if slope is None else f'{slope:.3f}':>8s} {n['cpu_s'] or 0:7.1f} "
                     f"{'-' if n['frames_out'] is None else n['frames_out']!s:>7s} "
                     + " ".join(f"{la.get(k, '-')!s:>7s}" for k in ("p50", "p95", "p99")))
    lines.append(f"{'minute':>6s} {'in':>6s} {'out':>6s} {'drops':>6s} {'p50 ms':>7s} "
                 f"{'p95 ms':>7s} {'p99 ms':>7s} {'falls':>6s} {'failsafe':>8s}")
    for m in r["per_minute"]:
        la = m["latency_ms"] or {}
        lines.append(f"{m['minute']:6d} {m['frames_in']:6d} {m['frames_out']:6d} "
                     f"{m['drops']:6d} " + " ".join(f"{la.get(k, '-')!s:>7s}"
                                                    for k in ("p50", "p95", "p99"))
                     + f" {m['fall_resets']:6d} {m['failsafe_resets']:8d}")
    return "\n".join(lines)
