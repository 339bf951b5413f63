"""`ego_pose run`: the whole graph on a recording, as separate processes, then the numbers.

The nodes (camera_vio_node, kinematic_node, object_pose_node, physics_policy_node, recorder,
bag_player) run as the executables `ros2 run` starts, each in its own process group, on a
private ROS_DOMAIN_ID with discovery kept on localhost. The recorder writes the estimates
(graph.ESTIMATE_TOPICS: the head pose, the kinematic and physics poses, the objects, /diagnostics)
to OUT/estimate.mcap; with ``record_features`` also the intermediate features, the flow and the
regressor's context (graph.FEATURE_TOPICS), which are most of the bytes and cost the recorder two
more messages a frame. Where the recording has ground truth, the
estimate is compared with it frame by frame (same image stamps): OUT/metrics.json and a
table. OUT/estimate.mp4 shows the estimate (left) beside the ground truth (right) from a
third-person camera, with the objects. Every child is stopped and reaped at the end, on an
error and on Ctrl-C.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import sys
import time
from pathlib import Path

import numpy as np

from ego_pose_ros import graph as G
from ego_pose_ros import recording as rec
from ego_pose_ros.atomic import write_text_atomic
from ego_pose_ros.evaluation.metrics import aggregate, evaluate_motion
from ego_pose_ros.evaluation.video import VIDEO_SIZE, render_comparison
from ego_pose_ros.graph import IN_FLIGHT
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.launcher import Graph, RunError, check_namespace, next_domain
from ego_pose_ros.ros.foxglove_live import FoxgloveLive
from ego_pose_ros.ros.watch import GraphWatch
from ego_pose_ros.scene.catalog import load_catalog

NODES = G.ESTIMATOR
SAMPLE = Path("bags") / "samples" / "take_0000"


def shipped(relative: str | Path) -> Path | None:
    """A shipped file or folder (``bags/...``, ``config/...``): in this checkout, or installed
    under share/ego_pose_ros/; None when neither has it."""
    for root in (Path(__file__).resolve().parents[2], Path(sys.prefix) / "share" / "ego_pose_ros"):
        if (root / relative).exists():
            return root / relative
    return None


def default_bag() -> Path:
    """The shipped sample: in this checkout, or installed under share/ego_pose_ros/."""
    path = shipped(SAMPLE)
    if path is None or not path.is_dir():
        raise RunError(f"no shipped sample found ({SAMPLE} in the checkout or the install)")
    return path
METRIC_KEYS = ("E_root", "E_joint", "E_vel", "A_accel", "E_mpjpe")
SCORED_ARRAYS = ("gt_qpos", "est_qpos", "stamps", "gt_rows")  # evaluate_run's, per frame


def _prepare(out: Path, namespace: str | None, domain: int | None):
    """OUT made and cleared of an earlier run's estimate; the checked namespace, the domain
    (default: a private one), and the graph's process group and its observer there."""
    out.mkdir(parents=True, exist_ok=True)
    estimate_dir = out / "estimate"
    for stale in (estimate_dir, out / "estimate.partial"):
        if stale.exists():
            shutil.rmtree(stale)
    namespace = check_namespace(namespace)
    domain = next_domain() if domain is None else int(domain)
    return (estimate_dir, namespace, domain, Graph(domain, out, namespace),
            GraphWatch(domain, namespace))


def _play(graph: Graph, watch: GraphWatch, play) -> dict[str, float]:
    """Start the player, spin the observer until it exits and the last estimates are through
    (none for 1.5 s); the CPU seconds each process spent on the playback (start-up, its
    imports and models, not counted)."""
    cpu_before = graph.cpu_seconds()
    player = graph.start(play.name, *play.ros_args())
    player_cpu = {}
    while player.poll() is None:
        watch.spin(0.05)
        now = graph.cpu_seconds(["bag_player"])
        if now and "bag_player" not in cpu_before and watch.outputs:
            cpu_before.update(now)  # the player from its first frame, not its start-up
        player_cpu = now or player_cpu  # until it exits
        if graph.dead():
            break
    last = len(watch.outputs)
    idle_since = time.monotonic()
    while time.monotonic() - idle_since < 1.5:
        watch.spin(0.1)
        if len(watch.outputs) != last:
            last, idle_since = len(watch.outputs), time.monotonic()
    cpu_after = {**player_cpu, **graph.cpu_seconds()}
    return {n: round(t - cpu_before.get(n, 0.0), 3) for n, t in cpu_after.items()}


def run_graph(bag: Path, out: Path, rate: float = 1.0, progress: bool = True,
              policy: str | None = None, in_flight: int = IN_FLIGHT,
              record_features: bool = False, namespace: str | None = None,
              domain: int | None = None, objects: str | Path | None = None,
              foxglove: int | None = None, log=print, adapt: bool | str = False,
              passes: int = 1) -> dict:
    """``namespace``: every node of the graph in it (``--ros-args -r __ns:=NS``, their topic
    names being relative); ``domain``: the ROS_DOMAIN_ID (default: a private one per run),
    so that graphs in different namespaces can share one; ``foxglove``: serve the estimate
    live on a Foxglove WebSocket server on this loopback port (ros/foxglove_live.py; 0: any
    free one); ``adapt``: the physics node adapts its policy online; ``passes``: the
    recording played that many times in a row."""
    bag = Path(bag)
    topics = rec.list_topics(bag)  # a RecordingError names what is wrong with it
    images = [t for t in (rec.IMAGE, rec.IMAGE_COMPRESSED) if t in topics]
    if not images or rec.VIO not in topics:
        raise RunError(f"{bag}: expected camera images and {rec.VIO}, found {sorted(topics)}")
    estimate_dir, namespace, domain, graph, watch = _prepare(out, namespace, domain)
    live = None
    if foxglove is not None:
        try:
            live = FoxgloveLive(watch.node, int(foxglove))
        except Exception as exc:  # a port in use, or no foxglove-sdk: say so, stop nothing
            watch.close()
            raise RunError(f"cannot serve Foxglove on port {foxglove}: {exc}") from exc
        log(f"Foxglove: open {live.url} (Open connection > Foxglove WebSocket)")
    codes: dict[str, int] = {}
    t_start = time.monotonic()
    # the graph launch/estimator.launch.py starts too (ego_pose_ros/graph.py): the recorder
    # and the estimator first, the player once they are up
    *nodes, play = G.graph(bag, policy, rate, estimate_dir, record_features, in_flight,
                           objects, adapt, passes)
    try:
        for spec in nodes:
            graph.start(spec.name, *spec.ros_args())
        missing = watch.wait_for(
            publishers={"ego/flow": 1, "ego/kinematic/joint_states": 1,
                        "ego/pose/joint_states": 1},
            subscribers={"ego/flow": 1 + record_features, "ego/kinematic/joint_states": 2,
                         "ego/kinematic/context": 1 + record_features,
                         "ego/pose/joint_states": 2,
                         "ego/head/pose": 2},
            timeout=60.0, alive=lambda: not graph.dead())
        if missing:
            raise RunError(f"the graph did not come up: {missing}; dead: {graph.dead()}; "
                           f"logs in {out}")
        cpu = _play(graph, watch, play)
        diagnostics = dict(watch.diagnostics)
    finally:
        codes = graph.stop_all()
        if live is not None:
            forwarded = dict(live.forwarded)
            live.close()
        watch.close()
    wall = time.monotonic() - t_start
    mcap = estimate_dir / "estimate.mcap"
    if not mcap.is_file():
        raise RunError(f"the recorder wrote no estimate (exit codes {codes}); logs in {out}")
    os.replace(mcap, out / "estimate.mcap")
    shutil.rmtree(estimate_dir, ignore_errors=True)
    latency = watch.latencies_ms()
    # real-time factor: recording time covered by the estimates over the wall time they took
    out_stamps = sorted(watch.outputs)
    realtime_factor = None
    if len(out_stamps) > 10:
        wall_span = watch.outputs[out_stamps[-1]] - watch.outputs[out_stamps[0]]
        realtime_factor = (out_stamps[-1] - out_stamps[0]) / 1e9 / max(wall_span, 1e-9)
    extra = {"foxglove": {"url": live.url, "forwarded": forwarded}} if live is not None else {}
    return {**extra, "codes": codes, "diagnostics": diagnostics, "wall_s": wall,
            "passes": passes,
            "frames_out_live": len(watch.outputs), "latency_ms": latency,
            "realtime_factor": realtime_factor, "cpu_s": cpu}


def read_estimate(path: Path, layout) -> dict[int, np.ndarray]:
    """Image stamp -> estimated qpos, from /ego/pose/joint_states and /ego/pose/root."""
    joints, roots = {}, {}
    names = list(layout.joint_names)
    for topic, stamp, value in rec.iter_messages(path, ["/ego/pose/joint_states",
                                                        "/ego/pose/root"]):
        if topic == "/ego/pose/root":
            roots[stamp] = value
        else:
            order = [value["names"].index(n) for n in names]
            joints[stamp] = np.asarray(value["position"])[order]
    return {s: layout.compose_qpos(roots[s]["position"], roots[s]["quat_wxyz"], joints[s])
            for s in sorted(set(joints) & set(roots))}


def evaluate_run(bag: Path, out: Path, run: dict) -> dict:
    model = load_model()
    layout = JointLayout.from_model(model)
    estimate = read_estimate(out / "estimate.mcap", layout)
    physics = run["diagnostics"].get("physics_policy_node", {})
    latency = np.array(run.get("latency_ms", []))
    result = {"frames_out": len(estimate), "fall_resets": int(physics.get("fall_resets", -1)),
              "failsafe_resets": int(physics.get("failsafe_resets", -1)),
              "mode": physics.get("mode", "unknown"), "exit_codes": run["codes"],
              "wall_s": round(run["wall_s"], 2),
              "latency_ms_p50": round(float(np.percentile(latency, 50)), 2) if latency.size
              else None,
              "latency_ms_p95": round(float(np.percentile(latency, 95)), 2) if latency.size
              else None}
    truth = rec.read_recording(bag, images=False)
    passes = int(run.get("passes", 1))
    result["frames_in"] = len(truth.image_stamps_ns) * passes
    if run.get("realtime_factor"):
        result["realtime_factor"] = round(run["realtime_factor"], 2)
    if run.get("cpu_s"):
        result["cpu_s"] = run["cpu_s"]  # per process, from the playback's start to its end
    if run.get("foxglove"):
        result["foxglove"] = run["foxglove"]  # the live server and what it forwarded
    if not len(truth.gt_stamps_ns):
        return result  # no ground truth: nothing to score
    order = [truth.joint_names.index(n) for n in layout.joint_names]
    gt_all = layout.compose_qpos(truth.gt_root_position, truth.gt_root_quat_wxyz,
                                 truth.gt_joint_position[:, order])
    index = truth_index(truth.gt_stamps_ns, sorted(estimate), rec.time_range(bag), passes)
    stamps = [s for s in sorted(estimate) if s in index]
    if len(stamps) < 3:
        raise RunError(f"only {len(stamps)} of {result['frames_in']} frames were estimated: "
                       f"nothing to evaluate (the node logs in {out} say why)")
    est = np.stack([estimate[s] for s in stamps])
    gt = gt_all[[index[s] for s in stamps]]
    metrics = evaluate_motion(model, layout, est, gt, 30.0)
    action = truth.info.get("action", "take")
    table = aggregate([(action, {k: metrics[k] for k in METRIC_KEYS})])
    for row in table.values():
        row.pop("takes", None)
        row.update({"frames_in": result["frames_in"], "frames_out": len(estimate),
                    "fall_resets": result["fall_resets"],
                    "failsafe_resets": result["failsafe_resets"]})
    result["metrics"] = table
    result["action"] = action
    result["gt_qpos"], result["est_qpos"], result["stamps"] = gt, est, stamps
    result["gt_rows"] = [index[s] for s in stamps]  # each frame's row of the recording
    return result


def truth_index(gt_stamps: np.ndarray, stamps: list[int], time_range: tuple[int, int],
                passes: int = 1) -> dict[int, int]:
    """Estimate stamp -> row of the ground truth: the same stamp, or in a replay of
    ``passes`` passes (bag_player) the stamp less that pass's shift."""
    rows = {s: i for i, s in enumerate(np.asarray(gt_stamps).tolist())}
    period = rec.loop_period_ns(*time_range)
    out = {}
    for s in stamps:
        for k in range(passes):
            if s - k * period in rows:
                out[s] = rows[s - k * period]
                break
    return out


def format_metrics(result: dict) -> str:
    lines = [f"mode {result['mode']}: {result['frames_out']} of {result['frames_in']} frames "
             f"estimated, {result['fall_resets']} fall resets and "
             f"{result['failsafe_resets']} fail-safe resets, {result['wall_s']} s; "
             f"image-to-skeleton latency p50 {result['latency_ms_p50']} ms, "
             f"p95 {result['latency_ms_p95']} ms; playback at "
             f"{result.get('realtime_factor', '?')}x real time"]
    failed = {n: c for n, c in result["exit_codes"].items() if c != 0}
    if failed:
        lines.append(f"warning: nodes that did not exit cleanly: {failed} (their logs are "
                     "beside the estimate)")
    if "metrics" in result:
        lines.append(f"{'action':8s} " + " ".join(f"{k:>9s}" for k in METRIC_KEYS))
        for action, row in result["metrics"].items():
            lines.append(f"{action:8s} " + " ".join(f"{row[k]:9.3f}" for k in METRIC_KEYS))
    return "\n".join(lines)


def run(bag: Path | None, out: Path, rate: float, render: bool = True,
        policy: str | None = None, in_flight: int = IN_FLIGHT,
        record_features: bool = False, namespace: str | None = None,
        domain: int | None = None, objects: str | Path | None = None,
        video_size: tuple[int, int] = VIDEO_SIZE, foxglove: int | None = None,
        passes: int = 1) -> dict:
    """``policy``: the physics node's checkpoint (None: the shipped one); ``record_features``:
    also record /ego/flow and /ego/kinematic/context; ``namespace``, ``domain``,
    ``passes``: see :func:`run_graph`."""
    bag = Path(bag) if bag else default_bag()
    out = Path(out)
    if policy and not Path(policy).is_file():
        raise RunError(f"{policy}: no such policy checkpoint")
    if objects:
        load_catalog(objects)  # a CatalogError (a ValueError) says what is wrong, up front
    live = run_graph(bag, out, rate, policy=policy, in_flight=in_flight,
                     record_features=record_features, namespace=namespace, domain=domain,
                     objects=objects, foxglove=foxglove, passes=passes)
    result = evaluate_run(bag, out, live)
    summary = {k: v for k, v in result.items() if k not in SCORED_ARRAYS}
    write_text_atomic(out / "metrics.json", json.dumps(summary.get("metrics", summary), indent=1))
    if render and "metrics" in result:
        render_comparison(out / "estimate.mp4", bag, result, video_size)
    return summary


def run_live(out: Path, policy: str | None = None, objects: str | Path | None = None,
             record: bool = False, namespace: str | None = None, domain: int | None = None,
             foxglove: int | None = None, seconds: float | None = None, log=print) -> dict:
    """``ego_pose run --live``: the estimator alone on live input (a camera driver and a VIO
    node publishing camera/* and vio/odometry with sensor-data QoS in ``namespace``), with
    the recorder when ``record`` (OUT/estimate.mcap), until Ctrl-C or SIGTERM (or
    ``seconds``), then every node stopped and the recording closed. Returns, and writes to
    OUT/live.json, what came through: frames estimated, latency, the nodes' diagnostics."""
    out = Path(out)
    if policy and not Path(policy).is_file():
        raise RunError(f"{policy}: no such policy checkpoint")
    if objects:
        load_catalog(objects)
    estimate_dir, namespace, domain, graph, watch = _prepare(out, namespace, domain)
    fox = None
    # SIGINT and SIGTERM both raise KeyboardInterrupt, even where the parent ignored SIGINT
    # (a job started in the background of a shell without job control)
    previous = {sig: signal.signal(sig, signal.default_int_handler)
                for sig in (signal.SIGINT, signal.SIGTERM)}
    t0 = time.monotonic()
    try:
        if foxglove is not None:
            fox = FoxgloveLive(watch.node, int(foxglove))
            log(f"Foxglove: open {fox.url}")
        for spec in G.graph(None, policy, record=estimate_dir if record else None,
                            objects=objects):
            graph.start(spec.name, *spec.ros_args())
        missing = watch.wait_for(
            publishers={"ego/flow": 1, "ego/kinematic/joint_states": 1,
                        "ego/pose/joint_states": 1},
            subscribers={"ego/flow": 1, "ego/kinematic/joint_states": 1 + record,
                         "ego/head/pose": 3 + record, "ego/pose/joint_states": 1 + record},
            timeout=60.0, alive=lambda: not graph.dead())
        if missing:
            raise RunError(f"the graph did not come up: {missing}; dead: {graph.dead()}; "
                           f"logs in {out}")
        log(f"live: the graph is up in {namespace} on ROS_DOMAIN_ID {domain}, waiting for "
            f"camera/* and vio/odometry; Ctrl-C stops it", flush=True)
        shown = time.monotonic()
        try:
            while not graph.dead() and (seconds is None or time.monotonic() - t0 < seconds):
                watch.spin(0.2)
                if time.monotonic() - shown > 10.0:
                    shown = time.monotonic()
                    physics = watch.diagnostics.get("physics_policy_node", {})
                    log(f"live: {len(watch.outputs)} frames estimated, "
                        f"{physics.get('fall_resets', '?')} falls, "
                        f"{physics.get('failsafe_resets', '?')} fail-safe resets", flush=True)
        except KeyboardInterrupt:
            log("live: stopping", flush=True)
        dead = graph.dead()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        codes = graph.stop_all()
        if fox is not None:
            fox.close()
        watch.close()
    latency = np.array(watch.latencies_ms())
    summary = {"frames_out_live": len(watch.outputs), "exit_codes": codes,
               "dead": dead, "wall_s": round(time.monotonic() - t0, 2),
               "latency_ms_p50": round(float(np.percentile(latency, 50)), 2)
               if latency.size else None,
               "latency_ms_p95": round(float(np.percentile(latency, 95)), 2)
               if latency.size else None,
               "diagnostics": dict(watch.diagnostics)}
    mcap = estimate_dir / "estimate.mcap"
    if record and mcap.is_file():
        os.replace(mcap, out / "estimate.mcap")
        shutil.rmtree(estimate_dir, ignore_errors=True)
        summary["recording"] = str(out / "estimate.mcap")
    write_text_atomic(out / "live.json", json.dumps(summary, indent=1))
    return summary
