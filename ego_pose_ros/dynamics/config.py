"""The physics environment's settings, shared by training (dynamics/env.py), the inference
runner (dynamics/policy.py) and fine-tuning: kept apart from env.py so that the node-side
inference path needs neither gymnasium nor the training code."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from ego_pose_ros.dynamics import reward as rw
from ego_pose_ros.dynamics.failsafe import FailSafe


@dataclass(frozen=True)
class EnvConfig:
    horizon: int = 90  # control steps per episode (3 s)
    max_root_error_m: float = 0.5
    # 150 Hz physics, 5 substeps per 30 Hz control step: measured to track as well as 450 Hz x 15
    # (PD tracking of the true poses of 24 takes: 126 vs 119 falls, E_joint 0.589 vs 0.610 rad,
    # E_root 1.88 vs 1.79) at 2.6x less cost; see docs/PERFORMANCE.md.
    physics_hz: float = 150.0
    substeps: int = 5
    # solref's time constant (s) of every contact (SceneSim): MuJoCo's default 0.02 (and
    # checkpoints from before it) lets a loaded sole sink 5 mm on average and 10-30 mm in a
    # fifth of the frames; two physics steps is the stiffest MuJoCo keeps stable (see
    # docs/PERFORMANCE.md for what a stiffer contact measured)
    contact_timeconst: float = 0.02
    # sliding friction of a movable object (the box) against whatever it touches, the floor
    # and the hands (SceneSim: its geoms take precedence). MuJoCo's default 1.0 (and
    # checkpoints from before it) tips a 1.07 m box pushed at hand height over instead of
    # sliding it (it slides first only below depth / (2 height), 0.32 for the box at 1 m), so
    # the captured pushes could not be performed; see docs/PERFORMANCE.md
    box_friction: float = 1.0
    # the floor's contact margin (m, SceneSim's floor_margin): where the floor starts to push
    # on a sole. 0 (MuJoCo's, and checkpoints from before it) lets a loaded sole sink into the
    # floor before the contact holds it (1.6 mm on average on the avoid takes at 210 Hz and
    # 0.0096 s); see docs/PERFORMANCE.md for what a margin measured
    floor_margin: float = 0.0
    start_frames: tuple = ()  # draw the start among these frames only (empty: any frame)
    # share of episodes that start from the kinematic pose of the frame (moving with the
    # kinematic velocities, placed at the true root position and heading) instead of the
    # ground truth: the state the test-time fail-safe resets to
    kinematic_init_fraction: float = 0.0
    # the kinematic root relative to the simulated one in the state (ObservationLayout)
    root_target: bool = True
    # the VIO camera against the simulated head camera in the state (ObservationLayout)
    vio_head: bool = False
    weights: rw.RewardWeights = field(default_factory=rw.RewardWeights)
    # r_rp's K (m^-2): 45 gives 0.80 at the shipped policy's 7 cm root position error, so the
    # reward hardly tells 3 cm from 7; a run may train with a sharper one (a checkpoint from
    # before it gets 45, what it was trained with)
    root_position_scale: float = rw.K_ROOT_POSITION
    # r_rq's K (rad^-2): 40 scores the 1.8 deg the shipped policy's root tilts from the truth's
    # on the sit takes 0.96 and the placed regressor's 1.2 deg 0.98, while E_root, which weighs
    # an orientation error by the root's distance from the origin, tells them apart; a run may
    # train with a sharper one (a checkpoint from before it gets 40)
    root_orientation_scale: float = rw.K_ROOT_ORIENTATION
    # the smoothness term's share of the reward (reward.py, r_acc: the simulated hinges'
    # accelerations over the control step) and its K: reward = (1 - w) r + w r_acc before
    # the root force term. 0 (and checkpoints from before it): no such term. A policy trained
    # on and on gets jerkier (A_accel 16.6 -> 17.9 -> 19.5 over the default's last two 45-min
    # segments) while the truth's joints accelerate half as much (README, "The physics policy")
    smooth_weight: float = 0.0
    smooth_scale: float = rw.K_JOINT_ACCEL
    # training only: the share of episodes in which the kinematic targets stall, as a
    # regressor does that stops following the person (a test take's regressor stands while
    # the person sits down, README "The physics policy"): over a window of stale_target_s
    # (shortest, longest; s) drawn inside the episode, each frame's target is the window's
    # first pose placed on that frame's VIO camera, with zero hinge velocities
    # (TakeReference.with_stale_targets). The reward still scores the truth, so the policy
    # learns to follow VIO and the objects where its targets stop. 0 (and checkpoints from
    # before it): never
    stale_target_fraction: float = 0.0
    stale_target_s: tuple = (0.5, 2.0)
    # ends an episode (training) and resets the humanoid (test) by one rule; a checkpoint
    # from before it gets the default
    failsafe: FailSafe = field(default_factory=FailSafe)
    # egopose: the hinge angles its absolute action is centred on (EgoPose's a_ref, the mean
    # training pose; empty: the zero pose, as checkpoints from before it were trained)
    action_ref: tuple = ()

    def __post_init__(self):
        if not 0.0 <= self.smooth_weight < 1.0:
            raise ValueError(f"smooth_weight must lie in [0, 1), found {self.smooth_weight!r}")
        if not self.smooth_scale > 0.0:
            raise ValueError(f"smooth_scale must be > 0, found {self.smooth_scale!r}")
        if not 0.0 <= self.stale_target_fraction <= 1.0:
            raise ValueError("stale_target_fraction must lie in [0, 1], found "
                             f"{self.stale_target_fraction!r}")
        s = self.stale_target_s
        if not (len(s) == 2 and 0.0 < s[0] <= s[1]):
            raise ValueError("stale_target_s must be (shortest, longest) seconds with "
                             f"0 < shortest <= longest, found {s!r}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "EnvConfig":
        d = dict(d)
        d["start_frames"] = tuple(d.get("start_frames", ()))
        d["action_ref"] = tuple(d.get("action_ref", ()))
        if "stale_target_s" in d:
            d["stale_target_s"] = tuple(float(x) for x in d["stale_target_s"])
        if "weights" in d:
            d["weights"] = rw.RewardWeights(**d["weights"])
        if isinstance(d.get("failsafe"), dict):
            d["failsafe"] = FailSafe(**d["failsafe"])
        return cls(**d)
