"""`ego_pose bench`: where the time goes, measured on the machine it runs on, in one run.

- physics: MuJoCo steps per second of our humanoid in a take's scene (the policy's physics
  rate) beside gymnasium's Humanoid-v5 model (its own MJCF and timestep), both with zero
  control and lying in contact after they fall, and the same per degree of freedom
  (steps/s x nv); also ours holding a pose with its PD servos;
- each stage per frame on the sit sample: optical flow, regressor step, marker detection and
  PnP, policy step (physics substeps + MLP), message conversion (median and p95, ms);
- the whole graph (`ego_pose run` on the sit sample): the real-time factor when the player is
  paced on the graph's output (as fast as it keeps up, no frame dropped), and the
  image-to-skeleton latency at 1x (p50, p95);
- training: PPO samples per second with 1 and 2 rollout workers (rollout only, and with the
  update of both networks, as every iteration of a training run but its first few has it),
  and kinematic training frames per second.

The same without the installed script: ``python -m ego_pose_ros.cli bench``.
"""

from __future__ import annotations

import os
import platform
import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import gymnasium
import mujoco
import numpy as np

from ego_pose_ros.dataset.reader import read_take
from ego_pose_ros.dynamics.config import EnvConfig
from ego_pose_ros.dynamics.loop import objects_at
from ego_pose_ros.dynamics.policy import PolicyRunner
from ego_pose_ros.dynamics.ppo import PPOConfig
from ego_pose_ros.dynamics.reference import reference_paths
from ego_pose_ros.dynamics.sim import SceneSim
from ego_pose_ros.dynamics.tracking import PDTracker
from ego_pose_ros.dynamics.train import train_policy
from ego_pose_ros.evaluation.run import default_bag, run, shipped
from ego_pose_ros.geometry import object_yaw
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.kinematic.flow import FlowExtractor
from ego_pose_ros.kinematic.infer import KinematicEstimator
from ego_pose_ros.kinematic.train import TrainConfig, train
from ego_pose_ros.ros.bench import conversion_times_ms
from ego_pose_ros.scene.assemble import build_scene
from ego_pose_ros.scene.markers import MarkerModel, MarkerPoseEstimator
from ego_pose_ros.scene.objects import SceneObject


def samples_dir() -> Path:
    """The shipped sample takes (in this checkout, or installed under share/)."""
    return default_bag().parent


def shipped_config(name: str) -> Path:
    """A parameter file of config/ (in this checkout, or installed under share/)."""
    path = shipped(Path("config") / name)
    if path is None or not path.is_file():
        raise FileNotFoundError(f"no config/{name} in the checkout or the install")
    return path


def _stats(ms: np.ndarray) -> dict:
    return {"median_ms": round(float(np.median(ms)), 3),
            "p95_ms": round(float(np.percentile(ms, 95)), 3)}


def machine() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "mujoco": mujoco.__version__}


def _steps_per_s(model: mujoco.MjModel, data: mujoco.MjData, steps: int, ctrl=None) -> float:
    for _ in range(200):  # settle into contact
        if ctrl is not None:
            ctrl()
        mujoco.mj_step(model, data)
    t0 = time.perf_counter()
    for _ in range(steps):
        if ctrl is not None:
            ctrl()
        mujoco.mj_step(model, data)
    return steps / (time.perf_counter() - t0)


def physics(steps: int = 5000) -> dict:
    """Our humanoid in the sit sample's scene (chair, room), with zero control as gymnasium's
    model (both fall into contact), and holding its first pose with its PD servos; beside
    gymnasium's Humanoid-v5 model."""

    layout = JointLayout.from_model(load_model())
    take = read_take(samples_dir() / "take_0000", layout, images=False)
    cfg = EnvConfig()
    sim = SceneSim.for_config([SceneObject.from_description(d) for d in take.info["objects"]],
                              layout, cfg)
    sim.reset(take.qpos[0])
    target = layout.joint_angles(take.qpos[0])
    d, act = sim.data, layout.actuator_of_joint

    def hold():  # the scene's PD servos hold the first pose
        d.ctrl[act] = target

    ours_pd = _steps_per_s(sim.model, d, steps, hold)
    sim.reset(take.qpos[0])
    d.ctrl[:] = 0.0
    ours = _steps_per_s(sim.model, d, steps)
    gym_xml = Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / "humanoid.xml"
    gm = mujoco.MjModel.from_xml_path(str(gym_xml))
    gd = mujoco.MjData(gm)
    mujoco.mj_resetData(gm, gd)
    gym = _steps_per_s(gm, gd, steps)
    return {"sim_steps_per_s": round(ours), "sim_steps_per_s_holding_a_pose": round(ours_pd),
            "sim_nv": int(sim.model.nv), "sim_timestep_s": float(sim.model.opt.timestep),
            "gym_humanoid_steps_per_s": round(gym), "gym_humanoid_nv": int(gm.nv),
            "gym_humanoid_timestep_s": float(gm.opt.timestep),
            "steps_ratio": round(ours / gym, 3),
            "dof_steps_per_s": round(ours * sim.model.nv),
            "gym_dof_steps_per_s": round(gym * gm.nv),
            # from the reported (rounded) figures, so that the report agrees with itself
            "per_dof_ratio": round(round(ours * sim.model.nv) / round(gym * gm.nv), 3)}


def pd_control_step(frames: int | None = None) -> dict:
    """Milliseconds per 30 Hz control step of PD tracking of the sit sample's true poses (no
    objects): the Python PD law applied every substep vs MuJoCo's position servos (the same
    law, tests/test_pd_equivalence.py), at 450 Hz x 15 substeps and 150 Hz x 5 (what the
    policy uses): what those two changes bought."""
    layout = JointLayout.from_model(load_model())
    take = read_take(samples_dir() / "take_0000", layout, images=False)
    T = min(frames or take.num_frames, take.num_frames)
    out = {}
    for hz, substeps in ((450, 15), (150, 5)):
        for servo in (False, True):
            model, _ = build_scene([])
            model.opt.timestep = 1.0 / hz
            tracker = PDTracker(model, layout, substeps, servo=servo)
            tracker.reset(take.qpos[0])
            ms = []
            for t in range(1, T):
                target = layout.joint_angles(take.qpos[t])
                t0 = time.perf_counter()
                tracker.step(target)
                ms.append((time.perf_counter() - t0) * 1000)
            out[f"{hz}hz_{'servo' if servo else 'python_pd'}"] = _stats(np.asarray(ms))
    return out


def stages(policy: str | None = None) -> dict:
    """Each stage per frame over the sit sample's frames."""
    layout = JointLayout.from_model(load_model())
    take = read_take(samples_dir() / "take_0000", layout, images=True)
    T = take.num_frames
    K = np.asarray(take.camera["K"], float).reshape(3, 3)
    flow_ex = FlowExtractor()
    flows, t_flow = [], []
    for im in take.images:
        t0 = time.perf_counter()
        flows.append(flow_ex.step(im))
        t_flow.append(time.perf_counter() - t0)
    est = KinematicEstimator.from_checkpoint(None, layout)
    est.reset(take.qpos[0])
    outs, t_reg = [], []
    for f in flows:
        t0 = time.perf_counter()
        outs.append(est.step(f))
        t_reg.append(time.perf_counter() - t0)
    described = take.info["objects"]
    markers = MarkerPoseEstimator([MarkerModel.from_description(d) for d in described])
    t_det, first = [], {}
    for t, im in enumerate(take.images):
        t0 = time.perf_counter()
        found = markers.sightings(im, K, take.vio_position[t], take.vio_quat_wxyz[t])
        t_det.append(time.perf_counter() - t0)
        for name in found.keys() - first.keys():  # each object's first sighting
            first[name] = np.r_[found[name].position, object_yaw(found[name].quat_wxyz)]
    objs = [SceneObject.from_description(d) for d in described]
    track = {n: np.tile(v, (T, 1)) for n, v in first.items()}
    runner = PolicyRunner.from_checkpoint(policy, layout)
    runner.reset(outs[0].qpos, objects_at(objs, track, 0))
    t_pol, t_mlp = [], []
    for o in outs[1:]:
        placed = objects_at(objs, track, T - 1)
        t0 = time.perf_counter()
        runner.action(o.qpos, o.qvel[layout.joint_qvel], o.phi)
        t_mlp.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        runner.step(o.qpos, o.qvel[layout.joint_qvel], o.phi, placed)
        t_pol.append(time.perf_counter() - t0)
    conv = conversion_times_ms(take.images[0], flows[1], layout.joint_names,
                               runner.sim.body_pos(), runner.sim.body_quat(), outs[0].phi)
    ms = lambda x: np.asarray(x) * 1000  # noqa: E731
    return {"frames": T, "optical_flow": _stats(ms(t_flow)), "regressor_step": _stats(ms(t_reg)),
            "object_detection": _stats(ms(t_det)), "policy_step": _stats(ms(t_pol)),
            "policy_observation_and_mlp": _stats(ms(t_mlp)),
            "message_conversion": _stats(conv), "policy_fall_resets": runner.fall_resets}


def _cpu_per_frame(run: dict) -> dict:
    cpu = run.get("cpu_s") or {}
    per = {n: round(t / max(run["frames_in"], 1) * 1000, 2) for n, t in sorted(cpu.items())}
    return per | {"total": round(sum(per.values()), 2)} if per else {}


def graph(tmp: Path, fast_runs: int = 3) -> dict:
    """The real-time factor is the median of ``fast_runs`` paced runs (one run varies by
    +-15% on a 2-core machine); the frames are those of the slowest run."""
    fasts = [run(samples_dir() / "take_0000", tmp / f"fast{k}", rate=0.0, render=False)
             for k in range(fast_runs)]
    factors = [f.get("realtime_factor") or 0.0 for f in fasts]
    fast = fasts[int(np.argmin(factors))]
    live = run(samples_dir() / "take_0000", tmp / "live", rate=1.0, render=False)
    return {"realtime_factor": round(float(np.median(factors)), 2),
            "realtime_factor_runs": [round(f, 2) for f in factors],
            "fast_frames": f"{fast['frames_out']}/{fast['frames_in']}",
            "fast_dropped_frames": max(f["frames_in"] - f["frames_out"] for f in fasts),
            # CPU per frame of every process of the fastest run (its playback window)
            "cpu_ms_per_frame": _cpu_per_frame(fasts[int(np.argmax(factors))]),
            "latency_p50_ms": live["latency_ms_p50"], "latency_p95_ms": live["latency_ms_p95"],
            "live_frames": f"{live['frames_out']}/{live['frames_in']}"}


def training(tmp: Path, iterations: int = 4, samples_per_iter: int | None = None,
             data: Path | None = None) -> dict:
    """PPO and regressor training rates; ``samples_per_iter``: instead of the shipped
    config's (the tests' smaller iterations); ``data``: a copy of the samples to train on
    whose caches may already be filled (default: a new copy in ``tmp``)."""
    if data is None:
        data = tmp / "samples"
        shutil.copytree(samples_dir(), data)
    refs = reference_paths(data, None)
    out = {}
    # the shipped policy's own settings (epochs, minibatch, the value and policy updates side
    # by side), fewer iterations, every one of them with both updates as all but the first
    # few of a training run are
    shipped = PPOConfig.from_yaml(shipped_config("train_policy.yaml"))
    for workers in (1, 2):
        cfg = replace(shipped, workers=workers, iterations=iterations, checkpoint_every=1000,
                      max_minutes=60.0, value_warmup_iters=0,
                      samples_per_iter=samples_per_iter or shipped.samples_per_iter)
        hist = train_policy(refs, tmp / f"ppo{workers}.pt", cfg, log=lambda *_: None)["history"]
        later = hist[1:]  # the first iteration includes starting the workers
        out[f"ppo_{workers}_worker_rollout_samples_per_s"] = round(float(np.median(
            [h["samples_per_s"] for h in later])))
        out[f"ppo_{workers}_worker_samples_per_s"] = round(float(np.median(
            [h["samples"] / h["iteration_s"] for h in later])))
    out["ppo_samples_per_s"] = out["ppo_2_worker_samples_per_s"]
    summary = train(data, tmp / "kin.pt", TrainConfig(max_steps=40, eval_every=1000,
                                                      checkpoint_every=1000), progress=False)
    out["kinematic_train_frames_per_s"] = round(summary["frames_per_s"])
    return out


def bench(policy: str | None = None, with_graph: bool = True,
          with_training: bool = True) -> dict:
    result = {"machine": machine(), "date": time.strftime("%Y-%m-%d")}
    result["physics"] = physics()
    result["pd_control_step"] = pd_control_step()
    result["stages"] = stages(policy)
    with tempfile.TemporaryDirectory() as tmp:
        if with_graph:
            result["graph"] = graph(Path(tmp))
        if with_training:
            result["training"] = training(Path(tmp))
    flat = {"realtime_factor": result.get("graph", {}).get("realtime_factor"),
            "latency_p95_ms": result.get("graph", {}).get("latency_p95_ms"),
            "policy_step_ms": result["stages"]["policy_step"]["median_ms"],
            "sim_steps_per_s": result["physics"]["sim_steps_per_s"],
            "gym_humanoid_steps_per_s": result["physics"]["gym_humanoid_steps_per_s"],
            "ppo_samples_per_s": result.get("training", {}).get("ppo_samples_per_s")}
    return {**flat, **result}


TARGETS = (("realtime_factor", ">=", 5.0), ("latency_p95_ms", "<=", 20.0),
           ("policy_step_ms", "<=", 3.0), ("ppo_samples_per_s", ">=", 3000.0))


def format_report(r: dict) -> str:
    m = r["machine"]
    lines = [f"machine: {m['cpu']}, {m['cores']} cores; python {m['python']}, mujoco "
             f"{m['mujoco']}; {r['date']}", "", "physics"]
    p = r["physics"]
    lines += [f"  ours      {p['sim_steps_per_s']:>8} steps/s  nv {p['sim_nv']:>3}  "
              f"{p['dof_steps_per_s']:>9} dof-steps/s  (timestep {p['sim_timestep_s']:.5f} s; "
              f"{p['sim_steps_per_s_holding_a_pose']} steps/s holding a pose with its PD servos)",
              f"  gym       {p['gym_humanoid_steps_per_s']:>8} steps/s  nv "
              f"{p['gym_humanoid_nv']:>3}  {p['gym_dof_steps_per_s']:>9} dof-steps/s",
              f"  ratio     {p['steps_ratio']:.2f} per step, {p['per_dof_ratio']:.2f} per degree "
              "of freedom", "", "PD tracking, per control step (ms)   median      p95"]
    for k, v in r.get("pd_control_step", {}).items():
        lines.append(f"  {k:34s} {v['median_ms']:7.3f}  {v['p95_ms']:7.3f}")
    lines += ["", "stages per frame (ms)    median      p95"]
    for k, v in r["stages"].items():
        if isinstance(v, dict):
            lines.append(f"  {k:24s} {v['median_ms']:7.3f}  {v['p95_ms']:7.3f}")
    if "graph" in r:
        g = r["graph"]
        lines += ["", f"graph: {g['realtime_factor']}x real time as fast as it keeps up "
                      f"(median of {g['realtime_factor_runs']}; {g['fast_frames']} frames in "
                      f"the slowest); at 1x latency p50 {g['latency_p50_ms']} ms, "
                      f"p95 {g['latency_p95_ms']} ms ({g['live_frames']} frames)"]
        if g.get("cpu_ms_per_frame"):
            lines.append("  CPU per frame (ms) as fast as it keeps up: " + ", ".join(
                f"{k} {v}" for k, v in g["cpu_ms_per_frame"].items()))
    if "training" in r:
        t = r["training"]
        lines += ["", "training: PPO "
                  f"{t['ppo_1_worker_samples_per_s']} samples/s with 1 worker "
                  f"({t['ppo_1_worker_rollout_samples_per_s']} rollout only), "
                  f"{t['ppo_2_worker_samples_per_s']} with 2 "
                  f"({t['ppo_2_worker_rollout_samples_per_s']}); kinematic "
                  f"{t['kinematic_train_frames_per_s']} frames/s"]
    lines += ["", "targets"]
    for key, op, value in TARGETS:
        got = r.get(key)
        ok = got is not None and (got >= value if op == ">=" else got <= value)
        lines.append(f"  {key:20s} {op} {value:<8g} {got!s:>10}  {'met' if ok else 'NOT met'}")
    return "\n".join(lines)
