"""docs/RESULTS.md from a benchmark's results.json (evaluation/benchmark.py): the method
tables, the cross-subject block, the ablation, the physical-plausibility table, and what
the tables show against the seed's claims (:func:`checks`)."""

from __future__ import annotations

import numpy as np

from ego_pose_ros.dataset.takes import INTERACTIONS
from ego_pose_ros.dataset.takes import REPORT_ORDER as ACTIONS
from ego_pose_ros.evaluation.rows import ABLATION_ROWS, EXTRA_KEYS, MAIN_KEYS, METHODS, ROOT_KEYS


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.3f}"


def _main_table(block: dict, actions: list[str]) -> list[str]:
    head = "| method | " + " | ".join(f"{a} {k}" for a in actions for k in MAIN_KEYS) + " |"
    lines = [head, "|" + " --- |" * (1 + len(actions) * len(MAIN_KEYS))]
    for m, rows in block.items():
        lines.append(f"| {m} | " + " | ".join(_fmt(rows.get(a, {}).get(k)) for a in actions
                                               for k in MAIN_KEYS) + " |")
    return lines


def _extra_table(block: dict, actions: list[str]) -> list[str]:
    lines = ["| method | action | takes | " + " | ".join(EXTRA_KEYS) + " |",
             "|" + " --- |" * (3 + len(EXTRA_KEYS))]
    for m, rows in block.items():
        for a in actions:
            if a in rows:
                r = rows[a]
                lines.append(f"| {m} | {a} | {r['takes']} | "
                             + " | ".join(_fmt(r[k]) for k in EXTRA_KEYS) + " |")
    return lines


def _root_section(block: dict, actions: list[str]) -> list[str]:
    """E_root's parts per method and action, where the run measured them (results.json files
    from before they were have none)."""
    if not any("root_cm" in r for rows in block.values() for r in rows.values()):
        return []
    lines = ["## Where the root error lies", "",
             "The root's mean position error (cm), tilt (deg, between the up axes) and heading "
             "error (deg). E_root weighs an orientation error by the root's distance from the "
             "world origin (its translation column is t - R R_hat^T t_hat): one degree at 5 m "
             "counts about as much as 9 cm (evaluation/metrics.py, root_errors).", "",
             "| method | " + " | ".join(f"{a} {k}" for a in actions
                                       for k in ("E_root", *ROOT_KEYS)) + " |",
             "|" + " --- |" * (1 + 4 * len(actions))]
    for m, rows in block.items():
        lines.append(f"| {m} | " + " | ".join(_fmt(rows.get(a, {}).get(k)) for a in actions
                                               for k in ("E_root", *ROOT_KEYS)) + " |")
    return lines + [""]


def checks(result: dict) -> list[str]:
    """What the tables are expected to show, each judged from the numbers: for ours, and for
    ours_rfc where it ran."""
    out = _checks(result, "ours")
    if "ours_rfc" in result:
        out += _checks({k: v for k, v in result.items() if k != "ours_finetuned"}, "ours_rfc")
    return out


def _checks(result: dict, name: str) -> list[str]:
    out = []
    ours, others = result.get(name), [m for m in ("poseReg", "egopose") if m in result]
    if not ours:
        return out
    actions = [a for a in INTERACTIONS if a in ours]
    for k in ("E_root", "E_vel", "A_accel"):
        bad = [f"{a} ({name} {ours[a][k]:.3f}, {m} {result[m][a][k]:.3f})" for a in actions
               for m in others if ours[a][k] >= result[m][a][k]]
        out.append(f"- {name} below PoseReg and EgoPose on {k} for every action: "
                   + ("yes" if not bad else "no: " + "; ".join(bad)))
    if "poseReg" in result:
        bad = [f"{a} ({ours[a]['E_joint']:.3f} vs {result['poseReg'][a]['E_joint']:.3f})"
               for a in actions if ours[a]["E_joint"] > 1.1 * result["poseReg"][a]["E_joint"]]
        out.append(f"- {name} within 10% of PoseReg on E_joint: "
                   + ("yes" if not bad else "no: " + "; ".join(bad)))
    if "poseReg_vio" in result:
        vio = result["poseReg_vio"]
        bad = [f"{a} ({ours[a]['E_root']:.3f} vs {vio[a]['E_root']:.3f})"
               for a in actions if ours[a]["E_root"] > 1.1 * vio[a]["E_root"]]
        out.append(f"- {name} within 10% of PoseReg placed on VIO on E_root: "
                   + ("yes" if not bad else "no: " + "; ".join(bad)))
        for k in ("foot_skate_mm", "penetration_mm"):
            bad = [f"{a} ({ours[a][k]:.2f} vs {vio[a][k]:.2f})" for a in actions
                   if ours[a][k] is not None and vio[a][k] is not None
                   and ours[a][k] >= vio[a][k]]
            out.append(f"- {name} below PoseReg placed on VIO on {k}: "
                       + ("yes" if not bad else "no: " + "; ".join(bad)))
    if "ours_finetuned" in result:
        f = result["ours_finetuned"]
        bad = [f"{a} ({f[a]['E_root']:.3f} vs {ours[a]['E_root']:.3f})"
               for a in [*actions, "overall"] if f[a]["E_root"] >= ours[a]["E_root"]]
        out.append("- fine-tuning lowers E_root: " + ("yes" if not bad else "no: "
                                                        + "; ".join(bad)))
    s = [ours[a]["success"] for a in actions if ours[a]["success"] is not None]
    if s:
        rate = float(np.mean([ours[a]["success"] for a in actions
                              if ours[a]["success"] is not None]))
        out.append(f"- interaction success of {name} at least 90%: "
                   f"{'yes' if min(s) >= 0.9 else 'no'} (per action "
                   + ", ".join(f"{a} {_fmt(ours[a]['success'])}" for a in actions)
                   + f"; mean {rate:.2f})")
    return out


def _seen_text(trained: dict | None) -> str:
    """Whether the models behind a cross-subject table saw its subjects, from their
    checkpoints (``models_trained_on``)."""
    seen = {m: k for m, k in (trained or {}).items() if k != "cross_subject_split"}
    if trained and not seen:
        return ("Each model was trained on the `cross_subject_split` train set (its checkpoint "
                "says so) and never saw these subjects.")
    return ("NOT a cross-subject result: the models were trained on a split whose train set "
            "holds other takes of these subjects (" + ", ".join(
                f"{m} on `{k}`" for m, k in sorted(seen.items())) + "); these takes are "
            "unseen, their subjects are not.")


def _header(meta: dict) -> list[str]:
    return ["# Benchmark results", "",
            f"Generated by `{meta['command'] or 'ego_pose evaluate'}` on {meta['date']} "
            f"({meta['machine']}; {meta['wall_s']} s). Do not edit: rerun the command.", "",
            f"Data: `{meta['data']}`, split `{meta['split']}`, {meta['takes']} takes. "
            "Units: E_root (Frobenius norm of the root transform error), E_joint (rad), "
            "E_vel (rad/s), A_accel (rad/s^2, mean over elements), E_mpjpe (mm), foot "
            "skating (mm/frame in contact), penetration (mm below the floor), float_mm (mm "
            "above the floor, over the frames the lowest sole is within 2 cm of it), success "
            "(fraction of takes), fall_resets (physical falls per take: head under 0.6 m or "
            "pelvis under 0.3 m), failsafe_resets (resets per take by the fail-safe: root "
            "tilt against the VIO-placed kinematic pose, head camera against VIO), force_N "
            "and torque_Nm (the mean residual force and torque on the root per frame, "
            "ours_rfc's external help; zero for the others), root_cm, tilt_deg and yaw_deg "
            "(E_root's parts: the root's position error in cm, tilt and heading errors in "
            "degrees). Rows: "
            "ground_truth_pd is plain PD tracking of the true poses and ground_truth the same "
            "with a balance feedback made of the legs' own torques (dynamics/balance.py; no "
            "policy, no external force, no fail-safe: their fall_resets say how performable "
            "the truth is), ground_truth_policy an imitation "
            "policy (trained on true targets) tracking the truth under its fail-safe, "
            "poseReg the seed's "
            "PoseReg (root integrated from the first frame), poseReg_vio the same poses "
            "placed on the VIO camera every frame (the targets the policies follow). Each "
            "policy runs on the physics it was trained on (its checkpoint's rate, substeps "
            "and contact time constant), ground_truth_pd and ground_truth on ours'.", ""]


# the policies a run's meta names (key, as the tables call it); a run may lack the last two
RUN_POLICIES = (("policy", "ours"), ("egopose", "EgoPose"), ("rfc", "ours_rfc"),
                ("imitation", "ground_truth_policy"))


def _cross_section(result: dict, methods: list[str]) -> list[str]:
    meta, cross = result["meta"], result.get("cross_subject") or {}
    lines = ["## Cross-subject", ""]
    run = meta.get("cross_subject_run")
    if cross and run:
        c_methods = [m for m in METHODS if m in cross]
        c_actions = [a for a in (*ACTIONS, "overall") if a in cross[c_methods[0]]]
        return lines + [
            f"From `{run['command'] or 'ego_pose evaluate'}` ({run['date']}, "
            f"{run['takes']} takes of the held-out subjects; its results: "
            f"`{run['results']}`), with the regressor "
            f"`{run.get('kinematic') or 'shipped'}`, " + ", ".join(
                f"{name} `{run[key]}`" for key, name in RUN_POLICIES if run.get(key))
            + ". " + _seen_text(run.get("models_trained_on")), "",
            *_main_table(cross, c_actions), ""]
    if cross and meta.get("split_key") == "cross_subject_split":
        return lines + [
            "This run's takes are those of the held-out subjects (`cross_subject_split`), "
            "so the tables above are its cross-subject tables. "
            + _seen_text(meta.get("models_trained_on")), ""]
    if cross:
        c_actions = [a for a in (*ACTIONS, "overall") if a in cross[methods[0]]]
        return lines + [
            f"Takes of the held-out subjects ({len(meta['cross_subject_takes'])}: "
            f"{', '.join(meta['cross_subject_takes'])}), with this run's models. "
            + _seen_text(meta.get("models_trained_on")), "",
            *_main_table(cross, c_actions), ""]
    return lines + ["No take of a held-out subject in this selection.", ""]


def _ablation_section(result: dict) -> list[str]:
    lines = ["## Ablation", ""]
    if not result.get("ablation"):
        return lines + ["Not run (no fine-tuning, or no interaction take in the selection).",
                        ""]
    ab, keys = result["ablation"], ("E_root", "E_joint", "success")
    a_actions = [a for a in (*INTERACTIONS, "overall") if a in ab["residual"]]
    lines += [f"On {', '.join(result['meta']['ablation_takes'])}.", "",
              "| variant | " + " | ".join(f"{a} {k}" for a in a_actions for k in keys) + " |",
              "|" + " --- |" * (1 + 3 * len(a_actions))]
    for name, label in ABLATION_ROWS:
        rows = ab[name]
        lines.append(f"| {label} | " + " | ".join(_fmt(rows[a][k]) for a in a_actions
                                                  for k in keys) + " |")
    return lines + ["", *_cost_section(result)]


def _cost_section(result: dict) -> list[str]:
    """What one fine-tuning of each variant cost (its logs), and the ablation takes' curves."""
    cost = result.get("finetune_cost") or {}
    if not cost:
        return []
    lines = ["What one fine-tuning cost (mean per take, this machine) and how its reward and "
             "the head camera's error against VIO moved from the first PPO iteration to the "
             "last, and how many passed the check against VIO (dynamics/finetune.py, "
             "vio_check: a run that fails it keeps the weights it started from):", "",
             "| fine-tuning | takes | minutes | samples | iterations | stopped on plateau | "
             "reward | head error (m) | kept after the check |", "|" + " --- |" * 9]
    for v, c in cost.items():
        kept = "-" if c.get("checked") is None else f"{c['accepted']} of {c['checked']}"
        lines.append(f"| {v} | {c['takes']} | {c['minutes']:.2f} | {c['samples']:.0f} | "
                     f"{c['iterations']:.1f} | {c['plateau']} | {c['reward_first']:.3f} -> "
                     f"{c['reward_last']:.3f} | {c['head_error_m_first']:.3f} -> "
                     f"{c['head_error_m_last']:.3f} | {kept} |")
    lines.append("")
    for path in result["meta"].get("finetune_curves", []):
        lines += [f"![{path}]({path})", ""]
    return lines


def format_results(result: dict) -> str:
    """RESULTS.md of a results.json."""
    meta = result["meta"]
    methods = [m for m in METHODS if m in result]
    single = {m: result[m] for m in methods}
    actions = [a for a in (*ACTIONS, "overall") if a in result[methods[0]]]
    lines = [*_header(meta),
             "## Held-out subjects (cross_subject_split)"
             if meta.get("split_key") == "cross_subject_split" else "## Single-subject", "",
             *_main_table(single, actions), "", *_root_section(single, actions),
             *_cross_section(result, methods), *_ablation_section(result)]
    if meta.get("media"):
        lines += ["## Videos and strips", "",
                  "Ground truth and each method side by side (rendered in the true scene, "
                  "objects where they stand at the first frame):", ""]
        for m in meta["media"]:
            lines.append(f"![{m}]({m})" if m.endswith(".jpg") else f"- video: [{m}]({m})")
        lines.append("")
    lines += ["## Physical plausibility, interaction and falls", "",
              *_extra_table(single, actions), "", "## What the tables show", "",
              *checks(result), ""]
    if meta.get("finetune"):
        f = meta["finetune"]["ppo"]
        lines += [f"Fine-tuning: {f['iterations']} PPO iterations or {f['max_minutes']} min per "
                  f"run, whichever comes first, {f['workers']} workers, "
                  f"{f['samples_per_iter']} samples per iteration, seed {f['seed']}."]
    return "\n".join(lines) + "\n"
