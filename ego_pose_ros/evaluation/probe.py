"""`ego_pose probe-policy`: a policy's reward terms from fixed start states, step by step.

The training log's reward per step mixes what the policy does with where its episodes start
and end. An episode starts on the true or the kinematic pose, where the pose term r_p is high
by construction, and ends at the fail-safe; a policy that stays up longer averages over more
steps far from its start, so its reward per step can fall while it tracks better. The probe
holds both fixed: the same start states for every checkpoint (take, frame, and a true or
kinematic start, drawn once from a seed in the proportion training draws them), the policy's
mean action, ``steps`` control steps with neither the fail-safe nor the "lost" distance ending
them (a physical fall ends a start early and is counted), and every reward term averaged over
the starts at each step. The first steps say how the start state scores; the second half of
the window (``late``) scores the pose the policy itself drives the body to.

``zero_action`` runs the same variant and environment with a zero action: for EgoPose, whose
last layer starts at zero, that is the untrained policy (its a_ref); for ours, PD tracking of
the kinematic pose.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from ego_pose_ros.dynamics.env import EgoPoseEnv
from ego_pose_ros.dynamics.failsafe import OFF
from ego_pose_ros.dynamics.policy import PolicyRunner
from ego_pose_ros.dynamics.reference import TakeReference, reference_paths
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model

NEVER_LOST_M = 1e3  # the "lost" distance of the probe: no ending but a fall


def start_states(refs: list[TakeReference], starts: int, steps: int, seed: int,
                 kinematic_fraction: float) -> list[tuple[int, int, str]]:
    """``starts`` (take index, frame, init) drawn from ``seed``: frames that leave a whole
    window of ``steps`` in the take."""
    usable = [i for i, r in enumerate(refs) if r.num_frames > steps + 1]
    if not usable:
        raise ValueError(f"no take has more than {steps + 1} frames")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(starts):
        i = int(rng.choice(usable))
        frame = int(rng.integers(refs[i].num_frames - steps - 1))
        init = "kinematic" if rng.random() < kinematic_fraction else "ground_truth"
        out.append((i, frame, init))
    return out


def probe_policy(data_dir: str | Path, policy: str | Path | None = None, split: str = "train",
                 kinematic: str | Path | None = None, starts: int = 150, steps: int = 15,
                 seed: int = 7, zero_action: bool = False, takes: int | None = 60) -> dict:
    """Mean reward terms at each of ``steps`` control steps over ``starts`` fixed start
    states from the first ``takes`` takes of ``split`` (the module's docstring)."""
    if starts < 1 or steps < 2:
        raise ValueError(f"expected starts >= 1 and steps >= 2, found {starts} and {steps}")
    layout = JointLayout.from_model(load_model())
    runner = PolicyRunner.from_checkpoint(policy, layout)
    paths = reference_paths(data_dir, None if split == "all" else split, kinematic)
    refs = [TakeReference.load(p) for p in paths[:takes]]
    config = dataclasses.replace(runner.env_config, failsafe=OFF, max_root_error_m=NEVER_LOST_M)
    env = EgoPoseEnv(refs, layout, runner.variant, config)
    draws = start_states(refs, starts, steps, seed, runner.env_config.kinematic_init_fraction)
    names = env.reward_term_names
    sums = {k: np.zeros(steps) for k in ("reward", *names)}
    alive = np.zeros(steps)
    falls = 0
    for take, frame, init in draws:
        obs, _ = env.reset(options={"take": take, "frame": frame, "init": init})
        for k in range(steps):
            action = (np.zeros(env.action_space.shape) if zero_action
                      else runner.mean(runner.norm(obs)))
            obs, reward, _, _, info = env.step(action)
            alive[k] += 1
            sums["reward"][k] += reward
            for name in names:
                sums[name][k] += info["reward_terms"][name]
            if info["fell"]:
                falls += 1
                break
    by_step = {k: (v / np.maximum(alive, 1)).tolist() for k, v in sums.items()}
    late = slice(steps // 2, steps)
    return {"policy": str(policy or "the shipped policy"), "variant": runner.variant,
            "zero_action": zero_action, "split": split, "starts": starts, "steps": steps,
            "seed": seed, "falls": falls,
            "by_step": by_step,
            "mean": {k: float(np.mean(v)) for k, v in by_step.items()},
            "late": {k: float(np.mean(v[late])) for k, v in by_step.items()}}


def format_probe(result: dict) -> str:
    """The probe as a table: each term at the first, middle and last step, over the window,
    and over its second half."""
    steps = result["steps"]
    picks = sorted({0, steps // 2, steps - 1})
    head = ["term", *(f"step {k + 1}" for k in picks), "mean", "late half"]
    lines = [f"{result['policy']} ({result['variant']}"
             f"{', zero action' if result['zero_action'] else ''}): {result['starts']} starts "
             f"of {steps} steps on {result['split']} (seed {result['seed']}), "
             f"{result['falls']} falls",
             "| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for name, values in result["by_step"].items():
        cells = [f"{values[k]:.4f}" for k in picks]
        cells += [f"{result['mean'][name]:.4f}", f"{result['late'][name]:.4f}"]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
