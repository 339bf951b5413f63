"""Real turns: the CMU turning trials, found, measured and made ready to splice into takes.

The five trials of ``ego_pose_ros/data/cmu_turns`` (CMU subjects 16 and 47, the
MotionBuilder-friendly skeleton that :mod:`ego_pose_ros.motion.retarget` maps onto the
humanoid) are walks that turn: 90 deg left and right, veers of about 40 deg, and two
turn-arounds. Each is retargeted, turned into :class:`WalkFeatures` and searched for its
turns: stretches where the heading, smoothed over about a stride (SMOOTH_S), changes faster
than TURNING_RATE_DEG_S, by at least MIN_TURN_DEG in all. A :class:`TurnClip` is one turn
with the whole trial around it, so that a take can enter it from a walk before the turn
starts and leave it after the turn ends (:func:`ego_pose_ros.dataset.walks.splice`).
Mirrored copies (left for right) give every turn both ways.

The real turns also set the pace for synthesised ones: SYNTH_MAX_YAW_RATE_DEG_S, the cap on
any yaw rate the take generator adds to a walk, is just under the mean rate of the gentlest
real turn (a veer), measured by ``turn_stats`` (test_turns checks it stays below every real
turn).

Angles are radians unless a name says deg; "left" is a positive heading change (world z up).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np
from scipy.ndimage import uniform_filter1d

from ego_pose_ros.dataset.walks import WalkFeatures, mirror
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.motion.retarget import load_motion

SMOOTH_S = 1.0  # the heading is averaged over about one stride (two steps) ...
TURNING_RATE_DEG_S = 15.0  # ... and a walk whose averaged heading turns faster is turning
MIN_TURN_DEG = 20.0  # a turning stretch that turns less in all is sway, not a turn
MERGE_GAP_S = 0.3  # turning stretches this close together are one turn
TURN_AROUND_DEG = 150.0  # a turn of at least this much is a turn-around (sit takes use them)
# The cap on synthesised yaw rates: under the mean rate of the gentlest real turn (16_11
# veers at 29.6 deg/s, 20 deg a step; 16_13 at 34.7; the 90 deg turns at 50-62 deg/s and 44
# deg a step; the turn-arounds at 50-63 deg/s and 33-39 deg a step: `python -m
# ego_pose_ros.dataset.turns`). At the walks' 0.5-0.6 s a step it is 15-17 deg a step.
SYNTH_MAX_YAW_RATE_DEG_S = 29.0


def turns_dir() -> Path:
    """The folder of real turning trials shipped with the package (BVH files, README)."""
    return Path(str(resources.files("ego_pose_ros") / "data" / "cmu_turns"))


def smoothed_heading(features: WalkFeatures) -> np.ndarray:
    """(T,) heading relative to frame 0 (rad), averaged over SMOOTH_S: the pelvis sways
    by several degrees each step, the direction a walker goes does not."""
    window = max(1, int(round(SMOOTH_S * features.fps)))
    return uniform_filter1d(features.yaw(), window, mode="nearest")


def heading_change(features: WalkFeatures, window_s: float = SMOOTH_S) -> float:
    """Heading change over the whole walk (rad, + left): mean heading over its last
    ``window_s`` minus that over its first, so that a step's sway does not count."""
    n = max(1, min(features.num_frames // 2, int(round(window_s * features.fps))))
    yaw = features.yaw()
    return float(yaw[-n:].mean() - yaw[:n].mean())


def find_turns(features: WalkFeatures) -> list[tuple[int, int]]:
    """[start, end] frames (inclusive) of each turn, in order."""
    rate = np.degrees(np.gradient(smoothed_heading(features))) * features.fps
    turning = np.abs(rate) > TURNING_RATE_DEG_S
    runs, start = [], None
    for t, on in enumerate(np.append(turning, False)):
        if on and start is None:
            start = t
        elif not on and start is not None:
            runs.append([start, t - 1])
            start = None
    merged: list[list[int]] = []
    gap = MERGE_GAP_S * features.fps
    for run in runs:
        same_way = merged and np.sign(rate[merged[-1][0]]) == np.sign(rate[run[0]])
        if same_way and run[0] - merged[-1][1] <= gap:
            merged[-1][1] = run[1]
        else:
            merged.append(run)
    yaw = smoothed_heading(features)
    return [(a, b) for a, b in merged if abs(np.degrees(yaw[b] - yaw[a])) >= MIN_TURN_DEG]


def touchdowns(planted: np.ndarray) -> np.ndarray:
    """Frames where a foot becomes planted (either foot), sorted: the steps."""
    down = planted[1:] & ~planted[:-1]
    return np.sort(np.flatnonzero(down.any(axis=1)) + 1)


@dataclass
class TurnClip:
    """One real turn, with the whole trial around it.

    features: the trial's features (heading frame, the trial's 30 fps frames).
    start, end: the turn's first and last frames in them (inclusive).
    """

    name: str  # the trial, e.g. "16_17", or "16_17 (mirrored)"
    subject: str
    features: WalkFeatures
    start: int
    end: int

    @property
    def heading_change(self) -> float:
        """The turn's heading change (rad, + left), on the smoothed heading."""
        yaw = smoothed_heading(self.features)
        return float(yaw[self.end] - yaw[self.start])

    @property
    def duration_s(self) -> float:
        return (self.end - self.start + 1) / self.features.fps

    @property
    def steps(self) -> int:
        """Steps taken while turning (touchdowns of either foot)."""
        t = touchdowns(self.features.planted)
        return int(np.count_nonzero((t >= self.start) & (t <= self.end)))

    @property
    def is_turn_around(self) -> bool:
        return abs(np.degrees(self.heading_change)) >= TURN_AROUND_DEG

    def stats(self) -> dict:
        """Heading change (deg), duration (s), mean and peak rate (deg/s), steps, deg per
        step."""
        rate = np.degrees(np.gradient(smoothed_heading(self.features))) * self.features.fps
        change = float(np.degrees(self.heading_change))
        return {"trial": self.name, "heading_change_deg": round(change, 1),
                "duration_s": round(self.duration_s, 2),
                "mean_rate_deg_s": round(abs(change) / self.duration_s, 1),
                "peak_rate_deg_s": round(float(np.abs(rate[self.start:self.end + 1]).max()), 1),
                "steps": self.steps,
                "deg_per_step": round(abs(change) / max(1, self.steps), 1)}


def load_turns(folder: str | Path | None = None, model: mujoco.MjModel | None = None,
               layout: JointLayout | None = None, mirrored: bool = True) -> list[TurnClip]:
    """Every turn of every BVH trial in ``folder`` (default: the shipped ones), and, with
    ``mirrored``, each again reflected left for right. Raises ValueError for a folder
    without BVH files."""
    folder = turns_dir() if folder is None else Path(folder)
    files = sorted(folder.glob("*.bvh"))
    if not files:
        raise ValueError(f"{folder}: expected BVH turning trials (*.bvh), found none")
    model = load_model() if model is None else model
    layout = JointLayout.from_model(model) if layout is None else layout
    out = []
    for path in files:
        motion = load_motion(path, model).motion
        features = WalkFeatures.from_motion(motion, layout, model)
        variants = [(motion.name, features)]
        if mirrored:
            variants.append((f"{motion.name} (mirrored)", mirror(features, layout)))
        for name, f in variants:
            out += [TurnClip(name, motion.subject, f, a, b) for a, b in find_turns(f)]
    return out


def turn_stats(turns: list[TurnClip]) -> list[dict]:
    """:meth:`TurnClip.stats` of each turn that is not a mirrored copy."""
    return [t.stats() for t in turns if not t.name.endswith("(mirrored)")]


def main() -> None:
    """``python -m ego_pose_ros.dataset.turns [FOLDER]``: the real turns found, as JSON."""
    turns = load_turns(sys.argv[1] if len(sys.argv) > 1 else None, mirrored=False)
    print(json.dumps({"turns": turn_stats(turns),
                      "synth_max_yaw_rate_deg_s": SYNTH_MAX_YAW_RATE_DEG_S}, indent=1))


if __name__ == "__main__":
    main()
