"""Takes: about 6 s of one action (walk, sit, push, avoid) on real walks, with the objects.

Every take starts from a real walk of one subject (clips chained, see walks.py) at a start
position and facing drawn uniformly in a START_RADIUS_M circle, as in the seed. Heading
changes are added as a smooth yaw rate (random segments, plus a pull away from the walls).
Then, per action:

- walk: the steered walk, TAKE_FRAMES long.
- avoid: a walk with stronger turns; obstacles are then placed where the walk would have
  gone had it not turned, and elsewhere near the path, never closer than AVOID_CLEARANCE_M to
  the pelvis path, so the path misses them.
- sit: the walk slows down; then (synthesised) the person turns round in place towards a chair
  that is placed behind them, sits down, stays, and stands up again.
- push: the walk slows down to a push gait (time scale PUSH_TIME_SCALE); the arms
  (synthesised) reach a box in front of the person and stay on it while the person walks on
  and the box moves with the hands.

Synthesised frames are marked per frame in ``Take.synthetic``. A take whose body and objects
interpenetrate by more than MAX_PENETRATION_M in any frame is rejected (the caller draws
again).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from ego_pose_ros.dataset import poses
from ego_pose_ros.dataset.walks import WalkFeatures, chain, integrate
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.scene.assemble import ROOM_HALF_M, build_scene, deepest_penetration
from ego_pose_ros.scene.objects import SceneObject, make_box, make_chair, make_obstacle

ACTIONS = ("walk", "sit", "push", "avoid")
FPS = 30.0
TAKE_FRAMES = 180
START_RADIUS_M = 3.0
WALL_MARGIN_M = 1.5  # steer away from a wall closer than this
MAX_PENETRATION_M = 0.01
AVOID_CLEARANCE_M = 0.6  # pelvis path to obstacle edge
AVOID_OBSTACLES = (4, 7)
PUSH_TIME_SCALE = 0.45
PUSH_GAP_M = (0.52, 0.58)  # pelvis to the box's face when the hands arrive
PUSH_LEAN_RAD = (0.40, 0.55)  # forward lean of the spine while pushing
SIT_BACK_CLEARANCE_M = 0.19  # backrest's inner face to the seated pelvis origin
SIT_TURN_FRAMES, SIT_DOWN_FRAMES, SIT_STAY_FRAMES, SIT_UP_FRAMES = 36, 36, 36, 36


class TakeRejected(ValueError):
    """The drawn take is not valid (interpenetration, leaves the room): draw again."""


@dataclass
class Take:
    action: str
    qpos: np.ndarray  # (T, nq) humanoid
    synthetic: np.ndarray  # (T,) bool
    objects: list[SceneObject]
    object_poses: dict[str, np.ndarray]  # name -> (T, 7) position and quaternion (w x y z)
    source_clips: list[str]
    subject: str
    fps: float = FPS
    info: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return int(self.qpos.shape[0])

    def synthetic_ranges(self) -> list[list[int]]:
        """[first, last] frame ranges (inclusive) that are synthesised."""
        out, start = [], None
        for t, s in enumerate(self.synthetic):
            if s and start is None:
                start = t
            if not s and start is not None:
                out.append([start, t - 1])
                start = None
        if start is not None:
            out.append([start, len(self.synthetic) - 1])
        return out


def _yaw_schedule(rng, T: int, max_rate: float) -> np.ndarray:
    """A smooth random yaw rate (rad/s): segments of 1-2 s blended with smoothsteps."""
    rate = np.zeros(T)
    t, current = 0, 0.0
    while t < T:
        length = int(rng.integers(30, 61))
        target = float(rng.uniform(-max_rate, max_rate))
        ramp = poses.smoothstep(np.arange(length) / 15.0)
        rate[t:t + length] = (current + (target - current) * ramp)[:T - t]
        current, t = target, t + length
    return rate


def _steer(schedule: np.ndarray):
    """Yaw-rate controller: the schedule, plus a turn towards the centre near a wall."""
    def rate(t, xy, yaw):
        extra = schedule[min(t, len(schedule) - 1)]
        ahead = xy + 1.0 * np.array([np.cos(yaw), np.sin(yaw)])
        if np.abs(ahead).max() > ROOM_HALF_M - WALL_MARGIN_M:
            to_centre = np.arctan2(-xy[1], -xy[0])
            err = np.angle(np.exp(1j * (to_centre - yaw)))
            extra += float(np.clip(2.0 * err, -1.2, 1.2))
        return extra
    return rate


def _start(rng) -> tuple[np.ndarray, float]:
    r = START_RADIUS_M * np.sqrt(rng.uniform())
    a = rng.uniform(0, 2 * np.pi)
    return np.array([r * np.cos(a), r * np.sin(a)]), float(rng.uniform(-np.pi, np.pi))


def _in_room(xy: np.ndarray, margin: float = 0.5) -> bool:
    return bool(np.abs(xy).max() < ROOM_HALF_M - margin)


class TakeBuilder:
    """Builds takes for one subject's clips on one humanoid model."""

    def __init__(self, model: mujoco.MjModel, layout: JointLayout, walks: list[WalkFeatures],
                 subject: str):
        if not walks:
            raise ValueError(f"subject {subject}: no usable walks")
        self.model, self.layout, self.walks, self.subject = model, layout, walks, subject
        self.data = mujoco.MjData(model)

    def build(self, action: str, rng: np.random.Generator) -> Take:
        if action not in ACTIONS:
            raise ValueError(f"unknown action {action!r}; expected one of {ACTIONS}")
        take = getattr(self, f"_{action}")(rng)
        self._check(take)
        return take

    # -- the walk all actions start from ------------------------------------------------
    def _walk_frames(self, rng, T: int, time_scale: np.ndarray | None = None,
                     max_rate: float = 0.5):
        time_scale = np.ones(T) if time_scale is None else time_scale
        features = chain(self.walks, int(time_scale.sum()) + 20, rng)
        xy, yaw = _start(rng)
        traj = integrate(features, xy, yaw, time_scale, _steer(_yaw_schedule(rng, T, max_rate)))
        if not _in_room(traj.position[:, :2]):
            raise TakeRejected("the walk leaves the room")
        return traj, features

    def _take(self, action, qpos, synthetic, objects, features, poses_=None) -> Take:
        T = len(qpos)
        object_poses = {}
        for obj in objects:
            static = np.r_[obj.position, obj.quat_wxyz()]
            object_poses[obj.name] = np.tile(static, (T, 1))
        object_poses.update(poses_ or {})
        return Take(action, qpos, synthetic, objects, object_poses, features.source,
                    self.subject)

    def _walk(self, rng) -> Take:
        traj, features = self._walk_frames(rng, TAKE_FRAMES)
        return self._take("walk", traj.qpos(self.layout), np.zeros(TAKE_FRAMES, bool), [],
                          features)

    def _avoid(self, rng) -> Take:
        traj, features = self._walk_frames(rng, TAKE_FRAMES, max_rate=0.8)
        path = traj.position[:, :2]
        objects = []
        want = int(rng.integers(AVOID_OBSTACLES[0], AVOID_OBSTACLES[1] + 1))
        for _ in range(200):
            if len(objects) >= want:
                break
            t = int(rng.integers(10, TAKE_FRAMES - 30))
            ahead = float(rng.uniform(1.0, 2.0))
            side = float(rng.uniform(-1.2, 1.2))
            c, s = np.cos(traj.yaw[t]), np.sin(traj.yaw[t])
            centre = path[t] + ahead * np.array([c, s]) + side * np.array([-s, c])
            obstacle = make_obstacle(rng, len(objects))
            reach = obstacle.meta["side"] / np.sqrt(2.0)
            if np.linalg.norm(path - centre, axis=1).min() < AVOID_CLEARANCE_M + reach:
                continue
            if any(np.linalg.norm(o.position[:2] - centre) < reach + 0.5 for o in objects):
                continue
            if not _in_room(centre[None], 0.8):
                continue
            obstacle.position = np.array([centre[0], centre[1], 0.0])
            # the marker faces the walker at the moment it was placed
            obstacle.yaw = float(np.arctan2(path[t][1] - centre[1], path[t][0] - centre[0]))
            objects.append(obstacle)
        if len(objects) < AVOID_OBSTACLES[0]:
            raise TakeRejected("could not place enough obstacles beside the path")
        return self._take("avoid", traj.qpos(self.layout), np.zeros(TAKE_FRAMES, bool),
                          objects, features)

    def _sit(self, rng) -> Take:
        layout, model, data = self.layout, self.model, self.data
        walk_n = int(rng.integers(40, 60))
        slow = 15
        scale = np.ones(walk_n)
        scale[-slow:] = 1.0 - 0.5 * poses.smoothstep(np.arange(slow) / (slow - 1))
        traj, features = self._walk_frames(rng, walk_n, scale, max_rate=0.3)
        q_walk = traj.qpos(layout)
        f = np.array([np.cos(traj.yaw[-1]), np.sin(traj.yaw[-1])])
        chair = make_chair(rng)
        d = chair.meta["seat_depth"]
        stand_xy = traj.position[-1, :2] + 0.3 * f  # the turning step moves the pelvis on
        chair_xy = stand_xy + (d / 2 + 0.12) * f
        chair.position = np.array([*chair_xy, 0.0])
        chair.yaw = float(traj.yaw[-1] + np.pi)
        sit_xy = chair_xy + (-d / 2 + SIT_BACK_CLEARANCE_M) * (-f)
        if not _in_room(chair_xy[None], 0.8):
            raise TakeRejected("the chair would stand outside the room")
        stand_angles = poses.stand_pose(layout, features.angles)
        turn_dir = float(rng.choice([-1.0, 1.0]))
        yaw_sit = traj.yaw[-1] + turn_dir * np.pi
        half = 0.5 * yaw_sit
        q_stand = poses.put_on_floor(model, data, layout, layout.compose_qpos(
            np.array([*stand_xy, 1.0]), np.array([np.cos(half), 0, 0, np.sin(half)]),
            stand_angles))
        q_seated = poses.sit_pose(model, data, layout, stand_angles, chair.meta["seat_height"],
                                  sit_xy, yaw_sit)
        frames = [q_walk]
        # turn round: yaw, position and joints blend from the last walk frame to the stance
        s = poses.smoothstep((np.arange(SIT_TURN_FRAMES) + 1) / SIT_TURN_FRAMES)
        frames.append(_blend_qpos(layout, q_walk[-1], q_stand, s, yaw_from=traj.yaw[-1],
                                  yaw_to=yaw_sit))
        s = poses.smoothstep((np.arange(SIT_DOWN_FRAMES) + 1) / SIT_DOWN_FRAMES)
        down = _blend_qpos(layout, q_stand, q_seated, s)
        lean = np.sin(np.pi * s) * 0.35  # lean forward on the way down
        down[:, layout.joint_qpos[poses.joint_index(layout, "abdomen_y")]] += lean
        down = poses.pin_feet(model, data, layout, down, q_stand, q_seated, s)
        frames.append(down)
        frames.append(np.tile(q_seated, (SIT_STAY_FRAMES, 1)))
        up = down[::-1][:SIT_UP_FRAMES]
        frames.append(up)
        qpos = np.vstack(frames)
        synthetic = np.r_[np.zeros(walk_n, bool), np.ones(len(qpos) - walk_n, bool)]
        take = self._take("sit", qpos, synthetic, [chair], features)
        take.info["sit_frames"] = [walk_n + SIT_TURN_FRAMES + SIT_DOWN_FRAMES,
                                   walk_n + SIT_TURN_FRAMES + SIT_DOWN_FRAMES + SIT_STAY_FRAMES
                                   - 1]
        return take

    def _push(self, rng) -> Take:
        layout, model, data = self.layout, self.model, self.data
        walk_n = int(rng.integers(35, 55))
        reach_n, push_n = 15, TAKE_FRAMES - walk_n - 15
        scale = np.r_[np.ones(walk_n),
                      1.0 - (1.0 - PUSH_TIME_SCALE) * poses.smoothstep(
                          np.arange(reach_n) / (reach_n - 1)),
                      np.full(push_n, PUSH_TIME_SCALE)]
        T = len(scale)
        schedule = np.r_[_yaw_schedule(rng, walk_n, 0.3), np.zeros(T - walk_n)]
        features = chain(self.walks, int(scale.sum()) + 20, rng)
        xy, yaw = _start(rng)
        hold = np.r_[np.ones(walk_n), 1.0 - poses.smoothstep(np.arange(reach_n) / (reach_n - 1)),
                     np.zeros(push_n)]
        traj = integrate(features, xy, yaw, scale, _steer(schedule), own_turn=hold)
        if not _in_room(traj.position[:, :2]):
            raise TakeRejected("the push leaves the room")
        q = traj.qpos(layout)
        contact = walk_n + reach_n - 1
        # the push goes where the pelvis goes (a walk's pelvis heading can differ from its
        # direction of travel by several degrees)
        travel = traj.position[-1, :2] - traj.position[contact, :2]
        f = travel / np.linalg.norm(travel)
        left_dir = np.array([-f[1], f[0]])
        box = make_box(rng)
        hand_z = min(box.meta["height"] - 0.1, 1.1)
        gap = float(rng.uniform(*PUSH_GAP_M))  # pelvis to box face, along f
        lean = float(rng.uniform(*PUSH_LEAN_RAD))
        face = traj.position[contact, :2] + gap * f
        box.position = np.array([*(face + box.meta["depth"] / 2 * f), 0.0])
        box.yaw = float(np.arctan2(-f[1], -f[0]))
        wrist_back = 0.11  # wrist behind the face: the hand's capsule just touches it
        trunk = [layout.joint_qpos[poses.joint_index(layout, n)] for n in ("abdomen_y",
                                                                           "chest_y")]
        synthetic = np.zeros(T, bool)
        box_pose = np.tile(np.r_[box.position, box.quat_wxyz()], (T, 1))
        arms = _arm_qpos(layout)
        solved = poses.reach_start(layout, q[walk_n])[arms]
        for t in range(walk_n, T):
            advance = max(0.0, float((traj.position[t, :2] - traj.position[contact, :2]) @ f))
            face_t = face + advance * f
            if t > contact:
                box_pose[t, :2] = box.position[:2] + advance * f
            w = poses.smoothstep(np.array([(t - walk_n + 1) / reach_n]))[0]
            q[t, trunk] += w * lean / 2  # lean into the push, shared by both spine joints
            targets = [np.r_[face_t - wrist_back * f + side * 0.18 * left_dir, hand_z]
                       for side in (1.0, -1.0)]
            start = q[t].copy()
            start[arms] = solved
            reached = poses.push_pose(model, data, layout, start, *targets)
            solved = reached[arms]
            q[t, arms] = (1 - w) * q[t, arms] + w * solved
            synthetic[t] = True
        take = self._take("push", q, synthetic, [box], features, {"box": box_pose})
        take.info["contact_frame"] = contact
        take.info["push_direction"] = [round(float(f[0]), 4), round(float(f[1]), 4)]
        return take

    # -- validity -----------------------------------------------------------------------
    def _check(self, take: Take) -> None:
        if not take.objects:
            return
        scene, objects = build_scene(take.objects)
        data = mujoco.MjData(scene)
        nq = self.layout.nq
        for t in range(take.num_frames):
            data.qpos[:nq] = take.qpos[t]
            for name, adr in objects.free_qpos.items():
                data.qpos[adr:adr + 7] = take.object_poses[name][t]
            mujoco.mj_forward(scene, data)
            depth, pair = deepest_penetration(scene, data, objects)
            if depth > MAX_PENETRATION_M:
                raise TakeRejected(f"frame {t}: {pair} interpenetrate by {depth * 100:.1f} cm")


def _arm_qpos(layout: JointLayout) -> np.ndarray:
    names = [f"{s}_{b}_{a}" for s in "lr" for b in ("upper_arm", "forearm") for a in "xyz"]
    return layout.joint_qpos[[poses.joint_index(layout, n) for n in names]]


def _blend_qpos(layout: JointLayout, q0: np.ndarray, q1: np.ndarray, s: np.ndarray,
                yaw_from: float | None = None, yaw_to: float | None = None) -> np.ndarray:
    """Frames from q0 to q1 at the blend weights s: joints and root position linearly, the
    root orientation by slerp (or, given yaw_from/yaw_to, about z through that yaw range,
    so that a half turn goes the chosen way round)."""
    from scipy.spatial.transform import Rotation, Slerp

    out = q0 + s[:, None] * (q1 - q0)
    r0 = Rotation.from_quat(layout.root_quat(q0)[[1, 2, 3, 0]])
    r1 = Rotation.from_quat(layout.root_quat(q1)[[1, 2, 3, 0]])
    if yaw_from is None:
        rot = Slerp([0.0, 1.0], Rotation.concatenate([r0, r1]))(s)
    else:
        yaw = yaw_from + s * (yaw_to - yaw_from)
        tilt0 = Rotation.from_euler("z", -yaw_from) * r0
        tilt1 = Rotation.from_euler("z", -yaw_to) * r1
        tilt = Slerp([0.0, 1.0], Rotation.concatenate([tilt0, tilt1]))(s)
        rot = Rotation.from_euler("z", yaw[:, None]) * tilt
    quat = rot.as_quat()[:, [3, 0, 1, 2]]
    quat[np.sum(quat * layout.root_quat(q0), axis=1) < 0] *= -1
    out[:, layout.root_qpos + 3:layout.root_qpos + 7] = quat
    return out
