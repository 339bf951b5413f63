"""`ego_pose run --finetune online`: the graph on a replay with online adaptation
(physics_policy_node ``adapt: true``, dynamics/online.py), beside the same replay without it.

The recording is played ``passes`` times in a row (bag_player's ``passes``: a 6-second
sample ten times is a 60-second replay), first with the shipped settings into
OUT/without_adaptation/, then with adaptation into OUT. Both are scored against the
recording's ground truth frame by frame; OUT/metrics.json gains ``adaptation``:

- ``E_root_first_third``, ``E_root_last_third``: the adapted run's E_root over the first and
  the last third of its scored frames (the worker has had the time of two thirds by then);
- ``E_root_first_third_without``, ``E_root_last_third_without``: the same frames of the run
  without adaptation;
- ``rounds`` (weights the node took in), ``windows`` (handed to the worker), ``errors``,
  ``frames_in``, ``frames_out``, ``dropped`` and the real-time factor of both runs: the
  adaptation must not cost the graph a frame or real time.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ego_pose_ros.atomic import write_text_atomic
from ego_pose_ros.evaluation.metrics import e_root, root_transforms
from ego_pose_ros.evaluation.run import (SCORED_ARRAYS, default_bag, evaluate_run,
                                         format_metrics, run_graph)
from ego_pose_ros.evaluation.video import VIDEO_SIZE, render_comparison
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.launcher import RunError

WITHOUT = "without_adaptation"


def thirds_e_root(layout: JointLayout, est: np.ndarray, gt: np.ndarray) -> tuple[float, float]:
    """E_root over the first and the last third of the frames (in stamp order)."""
    n = len(est) // 3
    if n < 1:
        raise RunError(f"only {len(est)} frames were scored: too few for thirds")

    def part(sl: slice) -> float:
        M = root_transforms(layout.root_pos(est[sl]), layout.root_quat(est[sl]))
        M_hat = root_transforms(layout.root_pos(gt[sl]), layout.root_quat(gt[sl]))
        return e_root(M, M_hat)

    return part(slice(0, n)), part(slice(len(est) - n, len(est)))


def adaptation_summary(layout: JointLayout, adapted: dict, without: dict) -> dict:
    """metrics.json's ``adaptation`` from the two scored runs (evaluate_run's results)."""
    if "metrics" not in adapted or "metrics" not in without:
        raise RunError("the recording has no ground truth: adaptation cannot be scored")
    first, last = thirds_e_root(layout, adapted["est_qpos"], adapted["gt_qpos"])
    first_wo, last_wo = thirds_e_root(layout, without["est_qpos"], without["gt_qpos"])
    physics = adapted.get("diagnostics", {})
    return {"E_root_first_third": round(first, 4), "E_root_last_third": round(last, 4),
            "E_root_first_third_without": round(first_wo, 4),
            "E_root_last_third_without": round(last_wo, 4),
            "rounds": int(physics.get("adapt_rounds", 0)),
            "windows": int(physics.get("adapt_windows", 0)),
            "errors": int(physics.get("adapt_errors", 0)),
            "worker": physics.get("adapt_worker", "unknown"),
            "frames_in": adapted["frames_in"], "frames_out": adapted["frames_out"],
            "dropped": adapted["frames_in"] - adapted["frames_out"],
            "dropped_without": without["frames_in"] - without["frames_out"],
            "realtime_factor": adapted.get("realtime_factor"),
            "realtime_factor_without": without.get("realtime_factor"),
            "latency_ms_p95": adapted.get("latency_ms_p95"),
            "latency_ms_p95_without": without.get("latency_ms_p95")}


def run_online(bag: Path | None, out: Path, rate: float = 1.0, passes: int = 10,
               policy: str | None = None, render: bool = True,
               objects: str | Path | None = None,
               video_size: tuple[int, int] = VIDEO_SIZE, namespace: str | None = None,
               domain: int | None = None, foxglove: int | None = None,
               adapt_config: str | None = None, log=print) -> dict:
    """The replay without, then with, online adaptation (``adapt_config``: the fine-tuning
    YAML of each round; None: the worker's own); the adapted run's summary with
    ``adaptation`` (also in OUT/metrics.json). ``namespace``, ``domain``, ``foxglove``: see
    run_graph (both runs, one after the other)."""
    bag = Path(bag) if bag else default_bag()
    out = Path(out)
    if policy and not Path(policy).is_file():
        raise RunError(f"{policy}: no such policy checkpoint")
    if adapt_config and not Path(adapt_config).is_file():
        raise RunError(f"{adapt_config}: no such fine-tuning config")
    if passes < 1:
        raise RunError(f"passes must be >= 1, found {passes}")
    common = dict(policy=policy, objects=objects, passes=passes, namespace=namespace,
                  domain=domain, foxglove=foxglove)
    log(f"replay of {passes} passes without adaptation ({out / WITHOUT})", flush=True)
    live = run_graph(bag, out / WITHOUT, rate, **common)
    without = evaluate_run(bag, out / WITHOUT, live)
    log("the same replay with online adaptation", flush=True)
    live = run_graph(bag, out, rate, adapt=adapt_config or True, **common)
    adapted = evaluate_run(bag, out, live)
    adapted["diagnostics"] = live["diagnostics"].get("physics_policy_node", {})
    layout = JointLayout.from_model(load_model())
    summary = {k: v for k, v in adapted.items() if k not in (*SCORED_ARRAYS, "diagnostics")}
    summary["adaptation"] = adaptation_summary(layout, adapted, without)
    summary["metrics_without"] = without.get("metrics")
    write_text_atomic(out / "metrics.json", json.dumps(
        {**summary.get("metrics", {}), "adaptation": summary["adaptation"]}, indent=1))
    if render and "metrics" in adapted:
        render_comparison(out / "estimate.mp4", bag, adapted, video_size)
    return summary


def format_adaptation(summary: dict, out: str | Path) -> str:
    """The adapted run's table and what adaptation changed, as ``ego_pose run`` prints it."""
    a = summary["adaptation"]
    return "\n".join([
        format_metrics(summary),
        f"online adaptation: {a['rounds']} rounds taken in ({a['windows']} windows, "
        f"{a['errors']} errors, worker {a['worker']}); E_root first third "
        f"{a['E_root_first_third']:.3f} (without {a['E_root_first_third_without']:.3f}), "
        f"last third {a['E_root_last_third']:.3f} (without "
        f"{a['E_root_last_third_without']:.3f}); {a['frames_out']} of {a['frames_in']} "
        f"frames ({a['dropped']} dropped; without: {a['dropped_without']}), "
        f"{a['realtime_factor']}x real time (without {a['realtime_factor_without']}x)",
        f"wrote {out}/estimate.mcap, {out}/metrics.json and {out}/{WITHOUT}/"])
