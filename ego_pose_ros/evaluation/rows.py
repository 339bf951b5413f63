"""One method's numbers on one take, and their means per action: the rows of every physics
table (``ego_pose evaluate``'s results.json and RESULTS.md, ``ego_pose evaluate-policy``).

MAIN_KEYS are the seed's four metrics; EXTRA_KEYS what a reader of a physics estimate also
needs: the world-frame joint error, foot skating, penetration and floating (physical
plausibility),
interaction success, the resets (falls and fail-safe apart) and the mean help the root got
(force and torque per frame, zero but for residual root forces); ROOT_KEYS where E_root lies
(position in cm, tilt and heading in degrees: evaluation/metrics.py, root_errors).
"""

from __future__ import annotations

import numpy as np

from ego_pose_ros.dynamics.policy import PolicyRunner
from ego_pose_ros.dynamics.reference import TakeReference
from ego_pose_ros.evaluation.interaction import interaction_success
from ego_pose_ros.evaluation.metrics import evaluate_motion

MAIN_KEYS = ("E_root", "E_joint", "E_vel", "A_accel")
EXTRA_KEYS = ("E_mpjpe", "foot_skate_mm", "penetration_mm", "float_mm", "success",
              "fall_resets", "failsafe_resets", "force_N", "torque_Nm")
ROOT_KEYS = ("root_cm", "tilt_deg", "yaw_deg")
ROW_KEYS = MAIN_KEYS + EXTRA_KEYS + ROOT_KEYS
# ground_truth_pd: plain PD tracking of the true poses (what a body with no balance of its own
# does with a performable truth); ground_truth: the same PD tracking with the balance feedback
# of dynamics/balance.py (no learned part, no external force; every other row reads against
# it); poseReg: the seed's PoseReg,
# its root integrated from frame 0; poseReg_vio: the same poses placed on VIO every frame
# (the strongest kinematic estimate here, and the targets the policies follow)
# ours_rfc: ours with residual root forces, where a checkpoint is given (``rfc``);
# ground_truth_policy: an imitation policy (trained on true targets) tracking the truth among
# the true objects, where one is given (``imitation``): what a controller with balance does
# with the same truth
METHODS = ("ground_truth_pd", "ground_truth", "ground_truth_policy", "poseReg", "poseReg_vio", "egopose", "ours",
           "ours_rfc", "ours_finetuned")
ABLATION_ROWS = (("pd_target", "absolute PD target (EgoPose), no fine-tuning"),
                 ("residual", "residual on the kinematic pose (ours), no fine-tuning"),
                 ("head_only", "fine-tuned: head terms only"),
                 ("head_kin", "fine-tuned: head + kinematic regulariser"),
                 ("head_action", "fine-tuned: head + action regulariser"),
                 ("head_both", "fine-tuned: head + both regularisers"),
                 ("full_lambda", "fine-tuned: full reward with lambda_t (ours fine-tuned)"))


def method_row(model, layout, qpos, ref: TakeReference, objects, boxes, falls: int = 0,
               resets: int = 0, runner: PolicyRunner | None = None) -> dict:
    """One method's numbers on a take; ``runner``: the policy that simulated it (its mean
    root force and torque per frame, zero but for ours_rfc)."""
    m = evaluate_motion(model, layout, qpos, ref.gt_qpos, 30.0)
    ok = interaction_success(ref.action, objects, qpos, ref.gt_qpos, boxes,
                             ref.object_position)
    return {**{k: float(m[k]) for k in ROW_KEYS if k in m},
            "success": None if ok is None else float(ok), "fall_resets": float(falls),
            "failsafe_resets": float(resets),
            "force_N": runner.mean_force_N if runner is not None else 0.0,
            "torque_Nm": runner.mean_torque_Nm if runner is not None else 0.0}


def aggregate_rows(rows: list[tuple[str, dict]]) -> dict:
    """Mean per action and overall; ``success`` over the takes that have one (else None)."""
    groups: dict[str, list[dict]] = {}
    for action, row in rows:
        groups.setdefault(action, []).append(row)
        groups.setdefault("overall", []).append(row)
    out = {}
    for action, group in groups.items():
        agg = {}
        for k in ROW_KEYS:
            vals = [r[k] for r in group if r.get(k) is not None]
            agg[k] = float(np.mean(vals)) if vals else None
        out[action] = agg | {"takes": len(group)}
    return out
