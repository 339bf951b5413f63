"""Takes: about 6 s (sit: 7-10 s) of one action (walk, sit, push, avoid) on real walks, with
the objects.

Every take starts from a real walk of one subject (clips chained, see walks.py) at a start
position drawn uniformly in a paths.START_RADIUS_M circle, as in the seed, and a facing drawn
uniformly among those that keep the whole path in the room (FACING_DRAWS tries; if none
does, a pull away from the walls steers it). Turns are real where the data has them: the
walk is spliced into a real turning walk (turns.py: CMU subjects 16 and 47, 40 and 90 deg
turns and turn-arounds, each also mirrored) and out of it again, so the heading change and
the legs that make it are captured together. On top of that a gentle synthesised yaw rate
may bend the path (random 1-2 s segments, and the wall pull); it is turned about the planted
foot, never in double support, and capped at turns.SYNTH_MAX_YAW_RATE_DEG_S, the pace of the
gentlest real turn (walks.integrate, ``pivot``). Per action:

- walk: the walk, with one real turn in WALK_REAL_TURN_P of the takes, TAKE_FRAMES long.
- avoid: a walk with one or two real turns; obstacles are then placed where the walk would
  have gone had it not turned, and elsewhere near the path, never closer than
  AVOID_CLEARANCE_M to the pelvis path, so the path misses them.
- sit: the walk enters a real turn-around (47_01, either way round) and follows it for its
  first 80-110 deg; then (synthesised) the person turns the rest of the way round on the
  spot in two or three steps (stepping.py: each pivoting on one planted foot while the other
  steps, at most STEP_TURN_MAX_DEG per step, the real turn-arounds' pace) into a relaxed
  stance facing back along the approach, with a chair behind them; sits down, stays, and
  stands up again.
  (A walking turn-around cannot simply run to its end: the space behind a walker who has
  turned round is the path they came along, where the chair would stand.) Without
  turn-arounds, the walk slows down and the stepping turn makes the whole half turn.
- push: the walk slows down to a push gait (time scale PUSH_TIME_SCALE); the arms
  (synthesised) reach a box in front of the person and stay on it while the person walks on
  and the box moves with the hands.

Synthesised frames are marked per frame in ``Take.synthetic``, frames whose heading was
changed by a synthesised yaw rate in ``Take.steered``; the rest is captured motion (re-timed
where a walk slows down). A take whose body and objects interpenetrate by more than
MAX_PENETRATION_M in any frame is rejected (the caller draws again).
"""

from __future__ import annotations

import mujoco
import numpy as np

from ego_pose_ros.dataset import paths, poses, stepping
from ego_pose_ros.dataset.take import FPS, Take, TakeRejected
from ego_pose_ros.dataset.turns import SYNTH_MAX_YAW_RATE_DEG_S, TurnClip, smoothed_heading
from ego_pose_ros.dataset.walks import BLEND_FRAMES, WalkFeatures, chain, integrate, splice
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.scene.assemble import build_scene, deepest_penetration
from ego_pose_ros.scene.objects import make_box, make_chair, make_obstacle

ACTIONS = ("walk", "sit", "push", "avoid")  # the one list of actions (the plan draws in this order)
INTERACTIONS = tuple(a for a in ACTIONS if a != "walk")  # with an object to interact with
REPORT_ORDER = INTERACTIONS + tuple(a for a in ACTIONS if a not in INTERACTIONS)  # tables
TAKE_FRAMES = 180
FACING_DRAWS = 12  # facings tried for a path that stays in the room, before steering
MAX_PENETRATION_M = 0.01
AVOID_CLEARANCE_M = 0.6  # pelvis path to obstacle edge
AVOID_OBSTACLES = (4, 7)
AVOID_REAL_TURNS = (1, 2)
WALK_REAL_TURN_P = 0.75
SYNTH_MAX_RATE = float(np.radians(SYNTH_MAX_YAW_RATE_DEG_S))  # rad/s
WALK_YAW_RATE = 0.3  # rad/s: the synthesised yaw schedules' bound before the cap
PUSH_TIME_SCALE = 0.45
PUSH_GAP_M = (0.52, 0.58)  # pelvis to the box's face when the hands arrive
PUSH_LEAN_RAD = (0.40, 0.55)  # forward lean of the spine while pushing
SIT_BACK_CLEARANCE_M = 0.19  # backrest's inner face to the seated pelvis origin
SIT_DOWN_FRAMES, SIT_STAY_FRAMES, SIT_UP_FRAMES = 36, 36, 36
SIT_REAL_TURN_DEG = (80.0, 110.0)  # how far the real turn-around turns before the stepping turn
TURN_ENTRY_FRAMES = (10, 45)  # a walk joins a turning trial this long before its turn
TURN_EXIT_FRAMES = (5, 35)  # ... and leaves it this long after


class TakeBuilder:
    """Builds takes for one subject's clips on one humanoid model; ``turns`` are the real
    turns (turns.load_turns) spliced into its walks, shared by every subject."""

    def __init__(self, model: mujoco.MjModel, layout: JointLayout, walks: list[WalkFeatures],
                 subject: str, turns: list[TurnClip] | tuple = ()):
        if not walks:
            raise ValueError(f"subject {subject}: no usable walks")
        self.model, self.layout, self.walks, self.subject = model, layout, walks, subject
        self.data = mujoco.MjData(model)
        self.side_turns = [t for t in turns if not t.is_turn_around]
        self.turn_arounds = [t for t in turns if t.is_turn_around]
        self.turn_names = {t.name for t in turns}

    def build(self, action: str, rng: np.random.Generator) -> Take:
        if action not in ACTIONS:
            raise ValueError(f"unknown action {action!r}; expected one of {ACTIONS}")
        take = getattr(self, f"_{action}")(rng)
        self._check(take)
        return take

    # -- the walk all actions start from ------------------------------------------------
    def _with_turns(self, rng, turns: list[TurnClip], min_frames: int, lead: int,
                    leave: bool = True) -> tuple[WalkFeatures, list[dict]]:
        """The subject's walk for about ``lead`` frames, spliced into each of ``turns`` in
        turn (a step or more before the turn starts) and, with ``leave``, out into the
        subject's walk again after the last (soon after it ends), at least ``min_frames``
        long. Returns the features and where each real turn lies in them."""
        out = chain(self.walks, lead + 60, rng)
        where = []
        for turn in turns:
            entry = (turn.start - TURN_ENTRY_FRAMES[1],
                     max(1, turn.start - TURN_ENTRY_FRAMES[0]))
            out, i, j = splice(out, (lead, lead + 30), turn.features, entry)
            first, last = i + turn.start - j, i + turn.end - j
            where.append({"clip": turn.name, "frames": [first, last],
                          "heading_change_deg": round(float(np.degrees(turn.heading_change)),
                                                      1)})
            lead = min(last + TURN_EXIT_FRAMES[0], out.num_frames - BLEND_FRAMES - 3)
        if leave:  # (the join is in the first half of ``follow``: it is twice as long)
            follow = chain(self.walks, 2 * max(min_frames - lead, 0) + 60, rng)
            out, _, _ = splice(out, (lead, lead + TURN_EXIT_FRAMES[1] - TURN_EXIT_FRAMES[0]),
                               follow, (0, max(1, follow.num_frames // 2)))
        return out, where

    def _place(self, rng, features: WalkFeatures, time_scale: np.ndarray,
               schedule: np.ndarray, own_turn: np.ndarray | None = None,
               steerable: np.ndarray | None = None):
        """Integrate ``features`` from a start drawn in the start circle, facing the first
        of FACING_DRAWS uniformly drawn headings that keeps the path in the room; if none
        does, the wall pull steers the first (in the frames ``steerable`` allows). Turns are
        pivoting and capped."""
        xy, yaw = paths.draw_start(rng)
        kw = dict(own_turn=own_turn, pivot=True, max_rate=SYNTH_MAX_RATE)
        shape = integrate(features, [0.0, 0.0], 0.0, time_scale, schedule, **kw).position[:, :2]
        for attempt in range(FACING_DRAWS):
            facing = yaw if attempt == 0 else float(rng.uniform(-np.pi, np.pi))
            c, s = np.cos(facing), np.sin(facing)
            if paths.in_room(xy + shape @ np.array([[c, s], [-s, c]])):
                return integrate(features, xy, facing, time_scale, schedule, **kw)
        traj = integrate(features, xy, yaw, time_scale, paths.steer(schedule, steerable), **kw)
        if not paths.in_room(traj.position[:, :2]):
            raise TakeRejected("the walk leaves the room")
        return traj

    def _walk_frames(self, rng, T: int, max_rate: float = WALK_YAW_RATE, real_turns: int = 0):
        """A walk of T frames with ``real_turns`` real turns (if there are any) and a
        synthesised yaw schedule up to ``max_rate`` elsewhere (rad/s, before the cap)."""
        time_scale = np.ones(T)
        need = T + 20
        where = []
        if real_turns and self.side_turns:
            picks = [self.side_turns[int(rng.integers(len(self.side_turns)))]
                     for _ in range(real_turns)]
            features, where = self._with_turns(rng, picks, need, int(rng.integers(15, 70)))
        else:
            features = chain(self.walks, need, rng)
        schedule = paths.yaw_schedule(rng, T, max_rate)
        steerable = np.ones(T, bool)
        for turn in where:  # a real turn is left as it was captured
            first, last = turn["frames"]
            steerable[max(0, first - TURN_ENTRY_FRAMES[0]):last + TURN_EXIT_FRAMES[0] + 1] = False
        schedule[~steerable] = 0.0
        traj = self._place(rng, features, time_scale, schedule, steerable=steerable)
        return traj, features, where

    def _take(self, action, qpos, synthetic, objects, features, poses_=None,
              traj=None) -> Take:
        T = len(qpos)
        object_poses = {}
        for obj in objects:
            static = np.r_[obj.position, obj.quat_wxyz()]
            object_poses[obj.name] = np.tile(static, (T, 1))
        object_poses.update(poses_ or {})
        added = np.zeros(T)
        if traj is not None:
            n = min(T, len(traj.added_yaw))
            added[:n] = traj.added_yaw[:n]
        walks = [c for c in features.source if c not in self.turn_names]  # the walker's
        return Take(action, qpos, synthetic, objects, object_poses, walks, self.subject,
                    added_yaw=added)

    def _walk(self, rng) -> Take:
        turns = int(rng.uniform() < WALK_REAL_TURN_P)
        traj, features, where = self._walk_frames(rng, TAKE_FRAMES, real_turns=turns)
        take = self._take("walk", traj.qpos(self.layout), np.zeros(TAKE_FRAMES, bool), [],
                          features, traj=traj)
        take.info["real_turns"] = _within(where, TAKE_FRAMES)
        return take

    def _avoid(self, rng) -> Take:
        turns = int(rng.integers(AVOID_REAL_TURNS[0], AVOID_REAL_TURNS[1] + 1))
        traj, features, where = self._walk_frames(rng, TAKE_FRAMES, real_turns=turns)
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
            if not paths.in_room(centre[None], 0.8):
                continue
            obstacle.position = np.array([centre[0], centre[1], 0.0])
            # the marker faces the walker at the moment it was placed
            obstacle.yaw = float(np.arctan2(path[t][1] - centre[1], path[t][0] - centre[0]))
            objects.append(obstacle)
        if len(objects) < AVOID_OBSTACLES[0]:
            raise TakeRejected("could not place enough obstacles beside the path")
        take = self._take("avoid", traj.qpos(self.layout), np.zeros(TAKE_FRAMES, bool),
                          objects, features, traj=traj)
        take.info["real_turns"] = _within(where, TAKE_FRAMES)
        return take

    def _approach(self, rng):
        """The walk up to where the sit take turns round on the spot: into a real
        turn-around (47_01, either way round) and on until it has turned by a random
        SIT_REAL_TURN_DEG, or, without turn-arounds, the subject's walk slowing down. Returns
        the trajectory, the features, where the real turn lies and the turn's direction."""
        if not self.turn_arounds:
            n = int(rng.integers(40, 60))
            slow = 15
            scale = np.ones(n)
            scale[-slow:] = 1.0 - 0.5 * poses.smoothstep(np.arange(slow) / (slow - 1))
            features = chain(self.walks, int(scale.sum()) + 20, rng)
            traj = self._place(rng, features, scale, np.zeros(n))
            return traj, features, [], float(rng.choice([-1.0, 1.0]))
        turn = self.turn_arounds[int(rng.integers(len(self.turn_arounds)))]
        features, where = self._with_turns(rng, [turn], 0, int(rng.integers(10, 25)),
                                           leave=False)
        first = where[0]["frames"][0]
        direction = float(np.sign(turn.heading_change))
        turned = direction * (smoothed_heading(features) - smoothed_heading(features)[first])
        cut = np.radians(rng.uniform(*SIT_REAL_TURN_DEG))
        if not (turned >= cut).any():
            raise TakeRejected(f"{turn.name} turns by less than {np.degrees(cut):.0f} deg")
        n = int(np.argmax(turned >= cut)) + 1
        traj = self._place(rng, features, np.ones(n), np.zeros(n))
        where[0]["frames"][1] = n - 1
        where[0]["turned_deg"] = round(float(np.degrees(turned[n - 1])), 1)
        return traj, features, where, direction

    def _sit(self, rng) -> Take:
        layout, model, data = self.layout, self.model, self.data
        traj, features, where, direction = self._approach(rng)
        q_walk = traj.qpos(layout)
        walk_n = len(q_walk)
        # Turn round on the spot to face back along the approach, stepping (synthesised).
        before = where[0]["frames"][0] if where else len(traj.yaw)
        approach = traj.yaw[max(0, before - int(FPS)):max(1, before)].mean()  # over a stride
        yaw_sit = float(approach + direction * np.pi)
        stand_angles = poses.stand_pose(layout, features.angles)
        turning, q_stand = stepping.step_turn(model, data, layout, q_walk[-1],
                                              float(traj.yaw[-1]), yaw_sit, stand_angles)
        g = np.array([np.cos(yaw_sit), np.sin(yaw_sit)])  # facing, away from the chair
        stand_xy = layout.root_pos(q_stand)[:2]
        chair = make_chair(rng)
        d = chair.meta["seat_depth"]
        chair_xy = stand_xy - (d / 2 + 0.12) * g
        chair.position = np.array([*chair_xy, 0.0])
        chair.yaw = yaw_sit
        sit_xy = chair_xy + (-d / 2 + SIT_BACK_CLEARANCE_M) * g
        if not paths.in_room(chair_xy[None], 0.8):
            raise TakeRejected("the chair would stand outside the room")
        q_seated = poses.sit_pose(model, data, layout, stand_angles, chair.meta["seat_height"],
                                  sit_xy, yaw_sit)
        frames = [q_walk, turning]
        s = poses.smoothstep((np.arange(SIT_DOWN_FRAMES) + 1) / SIT_DOWN_FRAMES)
        down = stepping.blend_qpos(layout, q_stand, q_seated, s)
        lean = np.sin(np.pi * s) * 0.35  # lean forward on the way down
        down[:, layout.joint_qpos[poses.joint_index(layout, "abdomen_y")]] += lean
        down = poses.pin_feet(model, data, layout, down, q_stand, q_seated, s)
        frames.append(down)
        frames.append(np.tile(q_seated, (SIT_STAY_FRAMES, 1)))
        up = down[::-1][:SIT_UP_FRAMES]
        frames.append(up)
        qpos = np.vstack(frames)
        synthetic = np.r_[np.zeros(walk_n, bool), np.ones(len(qpos) - walk_n, bool)]
        take = self._take("sit", qpos, synthetic, [chair], features, traj=traj)
        first = walk_n + len(turning) + SIT_DOWN_FRAMES
        take.info["sit_frames"] = [first, first + SIT_STAY_FRAMES - 1]
        take.info["real_turns"] = where
        take.info["stepping_turn_deg"] = round(float(np.degrees(yaw_sit - traj.yaw[-1])), 1)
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
        schedule = np.r_[paths.yaw_schedule(rng, walk_n, WALK_YAW_RATE), np.zeros(T - walk_n)]
        features = chain(self.walks, int(scale.sum()) + 20, rng)
        hold = np.r_[np.ones(walk_n), 1.0 - poses.smoothstep(np.arange(reach_n) / (reach_n - 1)),
                     np.zeros(push_n)]
        traj = self._place(rng, features, scale, schedule, own_turn=hold)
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
        arms = stepping.arm_qpos(layout)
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
        take = self._take("push", q, synthetic, [box], features, {"box": box_pose}, traj=traj)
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


def _within(turns: list[dict], T: int) -> list[dict]:
    """The real turns that start before frame T, their frames clipped to the take."""
    return [dict(t, frames=[t["frames"][0], min(t["frames"][1], T - 1)]) for t in turns
            if t["frames"][0] < T]
