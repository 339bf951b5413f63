"""`ego_pose run`: the whole graph on a recording, as separate processes, then the numbers.

The nodes (camera_vio_node, kinematic_node, object_pose_node, physics_policy_node, recorder,
bag_player) run as the executables `ros2 run` starts, each in its own process group, on a
private ROS_DOMAIN_ID with discovery kept on localhost. The recorder writes the estimates
(ESTIMATE_TOPICS: the head pose, the kinematic and physics poses, the objects, /diagnostics)
to OUT/estimate.mcap; with ``record_features`` also the intermediate features, the flow and the
regressor's context (FEATURE_TOPICS), which are most of the bytes and cost the recorder two
more messages a frame. Where the recording has ground truth, the
estimate is compared with it frame by frame (same image stamps): OUT/metrics.json and a
table. OUT/estimate.mp4 shows the estimate (left) beside the ground truth (right) from a
third-person camera, with the objects. Every child is stopped and reaped at the end, on an
error and on Ctrl-C.
"""

from __future__ import annotations

import itertools
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ego_pose_ros import graph as G
from ego_pose_ros.atomic import write_text_atomic
from ego_pose_ros.graph import ESTIMATE_TOPICS, FEATURE_TOPICS, IN_FLIGHT  # noqa: F401
from ego_pose_ros import recording as rec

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

class RunError(RuntimeError):
    pass


_RUNS = itertools.count()
DOMAINS = range(60, 102)  # ROS 2 domain ids up to 101 keep clear of ephemeral ports


def next_domain() -> int:
    """A domain id for the next run: never the same twice in a row from one process, so
    that a new graph never sees the last one's departed participants (DDS keeps them in
    its discovery data for a while)."""
    return DOMAINS[(os.getpid() + 7 * next(_RUNS)) % len(DOMAINS)]


def executable(name: str) -> str:
    """Where `ros2 run ego_pose_ros <name>` finds it, else the console script on PATH."""
    lib = Path(sys.prefix) / "lib" / "ego_pose_ros" / name
    if lib.is_file():
        return str(lib)
    found = shutil.which(name)
    if not found:
        raise RunError(f"cannot find the executable {name!r}: is the package installed?")
    return found


class Graph:
    """Child processes in their own process groups, always stopped and reaped."""

    def __init__(self, domain: int, log_dir: Path, namespace: str = "/"):
        self.namespace = namespace
        self.env = dict(os.environ, ROS_DOMAIN_ID=str(domain),
                        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1",
                        PATH=f"{Path(sys.executable).parent}:{os.environ.get('PATH', '')}")
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs = {}

    def cpu_seconds(self, names: list[str] | None = None) -> dict[str, float]:
        """CPU time (user + system, s) each running child has used so far (Linux /proc)."""
        tick = os.sysconf("SC_CLK_TCK")
        out = {}
        for name, proc in self.procs.items():
            if names is not None and name not in names:
                continue
            try:
                fields = Path(f"/proc/{proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
            except (OSError, IndexError):
                continue  # gone, or not Linux
            out[name] = (int(fields[11]) + int(fields[12])) / tick
        return out

    def start(self, name: str, *params: str) -> subprocess.Popen:
        log = open(self.log_dir / f"{name}.log", "w")
        self.logs[name] = log
        if self.namespace not in ("", "/"):
            params = (*params, "-r", f"__ns:={self.namespace}")
        args = [executable(name)] + (["--ros-args", *params] if params else [])
        proc = subprocess.Popen(args, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        self.procs[name] = proc
        return proc

    def dead(self) -> list[str]:
        return [n for n, p in self.procs.items() if p.poll() is not None and n != "bag_player"]

    def stop(self, name: str, timeout: float = 15.0) -> int:
        proc = self.procs[name]
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        self.logs[name].close()
        return proc.returncode

    def stop_all(self) -> dict[str, int]:
        order = [n for n in ("bag_player", *NODES, "recorder") if n in self.procs]
        return {n: self.stop(n) for n in order}


def check_namespace(namespace: str | None) -> str:
    """'/' for none; else an absolute ROS namespace ('wearer1' -> '/wearer1')."""
    if not namespace or namespace == "/":
        return "/"
    ns = "/" + namespace.strip("/")
    parts = ns[1:].split("/")
    if not all(p and (p[0].isalpha() or p[0] == "_") and all(c.isalnum() or c == "_" for c in p)
               for p in parts):
        raise RunError(f"namespace must be ROS names separated by / (letters, digits, _; "
                       f"not starting with a digit), found {namespace!r}")
    return ns


def _prepare(out: Path, namespace: str | None, domain: int | None):
    """OUT made and cleared of an earlier run's estimate; the checked namespace, the domain
    (default: a private one), and the graph's process group and its observer there."""
    from ego_pose_ros.ros.watch import GraphWatch

    out.mkdir(parents=True, exist_ok=True)
    estimate_dir = out / "estimate"
    for stale in (estimate_dir, out / "estimate.partial"):
        if stale.exists():
            shutil.rmtree(stale)
    namespace = check_namespace(namespace)
    domain = next_domain() if domain is None else int(domain)
    return (estimate_dir, namespace, domain, Graph(domain, out, namespace),
            GraphWatch(domain, namespace))


def run_graph(bag: Path, out: Path, rate: float = 1.0, progress: bool = True,
              policy: str | None = None, in_flight: int = IN_FLIGHT,
              record_features: bool = False, namespace: str | None = None,
              domain: int | None = None, objects: str | Path | None = None,
              foxglove: int | None = None, log=print) -> dict:
    """``namespace``: every node of the graph in it (``--ros-args -r __ns:=NS``, their topic
    names being relative); ``domain``: the ROS_DOMAIN_ID (default: a private one per run),
    so that graphs in different namespaces can share one; ``foxglove``: serve the estimate
    live on a Foxglove WebSocket server on this loopback port (ros/foxglove_live.py; 0: any
    free one)."""
    bag = Path(bag)
    topics = rec.list_topics(bag)  # a RecordingError names what is wrong with it
    images = [t for t in (rec.IMAGE, rec.IMAGE_COMPRESSED) if t in topics]
    if not images or rec.VIO not in topics:
        raise RunError(f"{bag}: expected camera images and {rec.VIO}, found {sorted(topics)}")
    estimate_dir, namespace, domain, graph, watch = _prepare(out, namespace, domain)
    live = None
    if foxglove is not None:
        from ego_pose_ros.ros.foxglove_live import FoxgloveLive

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
                           objects)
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
        cpu_before = graph.cpu_seconds()  # start-up (imports, models) is not playback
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
        # let the last frames through the graph: until no estimate arrives for 1.5 s
        last = len(watch.outputs)
        idle_since = time.monotonic()
        while time.monotonic() - idle_since < 1.5:
            watch.spin(0.1)
            if len(watch.outputs) != last:
                last, idle_since = len(watch.outputs), time.monotonic()
        diagnostics = dict(watch.diagnostics)
        cpu_after = {**player_cpu, **graph.cpu_seconds()}
        cpu = {n: round(t - cpu_before.get(n, 0.0), 3) for n, t in cpu_after.items()}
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
    from ego_pose_ros.evaluation.metrics import aggregate, evaluate_motion
    from ego_pose_ros.humanoid.layout import JointLayout
    from ego_pose_ros.humanoid.model import load_model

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
    result["frames_in"] = len(truth.image_stamps_ns)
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
    index = {s: i for i, s in enumerate(truth.gt_stamps_ns.tolist())}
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
    return result


VIDEO_SIZE = (1280, 480)  # the whole video: two panels side by side


def parse_size(text: str) -> tuple[int, int]:
    """'1280x480' -> (1280, 480): an even width (two panels) of at least 320, height >= 120."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise RunError(f"--size must be WIDTHxHEIGHT in pixels (e.g. 1280x480), found "
                       f"{text!r}") from None
    if w < 320 or h < 120 or w % 4:
        raise RunError(f"--size must be at least 320x120 with a width divisible by 4 (two "
                       f"panels of even width), found {text!r}")
    return w, h


def render_comparison(path: Path, bag: Path, result: dict,
                      size: tuple[int, int] = VIDEO_SIZE) -> int:
    """Estimate (left) beside ground truth (right), third-person camera following the truth,
    the objects where each simulation has them; each panel labelled (what it is, the frame,
    the time)."""
    import mujoco

    from ego_pose_ros.evaluation.video import label_panel, write_video
    from ego_pose_ros.humanoid.layout import JointLayout
    from ego_pose_ros.scene.assemble import build_scene
    from ego_pose_ros.scene.objects import SceneObject

    info = rec.read_recording(bag, images=False)
    objects = [SceneObject.from_description(o) for o in info.info.get("objects", [])]
    scene, layout_objects = build_scene(objects)
    layout = JointLayout.from_model(scene)
    data = mujoco.MjData(scene)
    index = {s: i for i, s in enumerate(info.gt_stamps_ns.tolist())}
    scene.geom_rgba[scene.geom("ceiling").id, 3] = 0.0  # seen from above
    scene.vis.global_.offwidth = max(scene.vis.global_.offwidth, size[0] // 2)
    scene.vis.global_.offheight = max(scene.vis.global_.offheight, size[1])

    width, height = size[0] // 2, size[1]
    mode = result.get("mode", "policy")
    titles = (f"estimate ({'physics policy' if mode == 'policy' else mode})", "ground truth")

    def frames():
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.distance, cam.elevation, cam.azimuth = 4.0, -20.0, 135.0
        with mujoco.Renderer(scene, height=height, width=width) as renderer:
            t0 = result["stamps"][0] if result["stamps"] else 0
            for k, (stamp, est, gt) in enumerate(zip(result["stamps"], result["est_qpos"],
                                                     result["gt_qpos"])):
                images = []
                for title, q in zip(titles, (est, gt)):
                    data.qpos[:len(q)] = q
                    for name, adr in layout_objects.free_qpos.items():
                        o = info.objects[name]
                        data.qpos[adr:adr + 3] = o["position"][index[stamp]]
                        data.qpos[adr + 3:adr + 7] = o["quat_wxyz"][index[stamp]]
                    mujoco.mj_forward(scene, data)
                    # from the room's centre side, so that no wall is in between
                    cam.lookat[:] = [gt[0], gt[1], 0.9]
                    cam.azimuth = float(np.degrees(np.arctan2(gt[1], gt[0])))
                    renderer.update_scene(data, cam)
                    images.append(label_panel(renderer.render().copy(), [
                        title, f"frame {k}  t {(stamp - t0) / 1e9:5.2f} s"]))
                yield np.concatenate(images, axis=1)

    return write_video(path, frames(), 30.0, (2 * width, height))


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
        video_size: tuple[int, int] = VIDEO_SIZE, foxglove: int | None = None) -> dict:
    """``policy``: the physics node's checkpoint (None: the shipped one); ``record_features``:
    also record /ego/flow and /ego/kinematic/context; ``namespace``, ``domain``: see
    :func:`run_graph`."""
    bag = Path(bag) if bag else default_bag()
    out = Path(out)
    if policy and not Path(policy).is_file():
        raise RunError(f"{policy}: no such policy checkpoint")
    if objects:
        from ego_pose_ros.scene.catalog import load_catalog

        load_catalog(objects)  # a CatalogError (a ValueError) says what is wrong, up front
    live = run_graph(bag, out, rate, policy=policy, in_flight=in_flight,
                     record_features=record_features, namespace=namespace, domain=domain,
                     objects=objects, foxglove=foxglove)
    result = evaluate_run(bag, out, live)
    summary = {k: v for k, v in result.items() if k not in ("gt_qpos", "est_qpos", "stamps")}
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
        from ego_pose_ros.scene.catalog import load_catalog

        load_catalog(objects)
    estimate_dir, namespace, domain, graph, watch = _prepare(out, namespace, domain)
    fox = None
    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)  # as Ctrl-C
    t0 = time.monotonic()
    try:
        if foxglove is not None:
            from ego_pose_ros.ros.foxglove_live import FoxgloveLive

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
        signal.signal(signal.SIGTERM, previous)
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
