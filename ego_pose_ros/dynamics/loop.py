"""The one loop that runs a controller over a take: what scoring (``ego_pose evaluate``,
``evaluate-policy``), test-time fine-tuning (dynamics/finetune.py) and the physics node all
do with the same targets.

A take's targets are anything with the attributes of :class:`TakeTargets`: the regressor's
kinematic pose of every frame (placed on VIO upstream), its hinge velocities and visual
context, the VIO camera track, and the objects as described; beside them, ``estimates``: each
object's (T, 4) position and yaw as the marker estimator tracks it (NaN until first seen).

- the start (:func:`start_state`): the kinematic pose of the frame, moving as the kinematic
  pose moves to the next frame;
- the objects (dynamics/objects.py): each enters the simulation when first seen; a box stays
  where it was first put (the simulation moves it), a chair or an obstacle follows its
  estimate until the kinematic root comes within reach of it;
- a step: :meth:`PolicyRunner.step` with the frame's kinematic target, the objects seen by
  then and the VIO camera pose the fail-safe checks the head against.

Scoring runs the whole take and lets a fall or the fail-safe reset the humanoid
(:func:`run_take`); fine-tuning runs windows of it and ends the window there.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from ego_pose_ros.dynamics.objects import placement_tracks
from ego_pose_ros.dynamics.observation import ObjectBatch, observation, observations
from ego_pose_ros.dynamics.policy import PolicyRunner
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.placement import kinematic_state
from ego_pose_ros.scene.objects import SceneObject

FPS = 30.0


class TakeTargets(Protocol):
    """What the loop reads of a take (TakeReference and finetune.RecordingTarget have it)."""

    objects: list[dict]  # descriptions; the poses come from the estimates
    kin_qpos: np.ndarray  # (T, nq), placed on VIO
    kin_joint_vel: np.ndarray  # (T, J)
    phi: np.ndarray  # (T, H)
    vio_position: np.ndarray  # (T, 3) camera, world
    vio_quat: np.ndarray  # (T, 4) w x y z

    @property
    def num_frames(self) -> int: ...


def objects_at(described: list[SceneObject], placed: dict[str, np.ndarray],
               t: int) -> list[SceneObject]:
    """The objects simulated at frame t: each whose ``placed`` track (T, 4: position, yaw;
    dynamics/objects.py, placement_tracks) is finite there, at that pose."""
    out = []
    for obj in described:
        track = placed.get(obj.name)
        if track is not None and np.isfinite(track[t, 0]):
            out.append(dataclasses.replace(obj, position=track[t, :3].copy(),
                                           yaw=float(track[t, 3])))
    return out


def start_state(layout: JointLayout, targets: TakeTargets,
                t: int) -> tuple[np.ndarray, np.ndarray]:
    """(qpos, qvel) a run starting at frame t starts from: the kinematic pose of t, its root
    moving as the kinematic root moves from t to t + 1 (the last frame: from t - 1), its hinges
    with the regressor's velocities."""
    T = targets.num_frames
    q = np.array(targets.kin_qpos[t], float)
    if t + 1 < T:
        _, v = kinematic_state(layout, targets.kin_qpos[t + 1], targets.kin_qpos[t],
                               targets.kin_joint_vel[t], FPS)
    else:
        _, v = kinematic_state(layout, q, targets.kin_qpos[t - 1] if t else None,
                               targets.kin_joint_vel[t], FPS)
    return q, v


class TakeLoop:
    """One controller on one take, frame by frame: the part scoring and fine-tuning share."""

    def __init__(self, runner: PolicyRunner, targets: TakeTargets,
                 estimates: dict[str, np.ndarray],
                 camera: tuple[np.ndarray, np.ndarray] | None = None):
        """``camera``: the VIO camera positions (T, 3) and quaternions (T, 4) the fail-safe
        checks the head against; by default the targets' own."""
        self.runner, self.targets, self.estimates = runner, targets, estimates
        self.described = [SceneObject.from_description(d) for d in targets.objects]
        self.placed = placement_tracks(self.described, estimates, targets.kin_qpos[:, :2])
        self.camera = camera if camera is not None else (targets.vio_position,
                                                         targets.vio_quat)
        self.t = 0
        self._objects: dict[int, list[SceneObject]] = {}

    def objects(self, t: int) -> list[SceneObject]:
        """The objects simulated at frame t, where they are placed then (computed once per
        frame of the take)."""
        if t not in self._objects:
            self._objects[t] = objects_at(self.described, self.placed, t)
        return self._objects[t]

    def start(self, t: int) -> None:
        """The humanoid at frame t's start state, among the objects seen by then."""
        q, v = start_state(self.runner.layout, self.targets, t)
        self.runner.reset(q, self.objects(t), v, camera=self._camera(t))
        self.t = t

    def _camera(self, t: int):
        return self.camera[0][t], self.camera[1][t]

    def observation(self) -> np.ndarray:
        """The policy's state for the step into frame t + 1 (the objects seen by then enter
        the simulation first, as :meth:`step` would put them); at the take's last frame,
        against that frame again (a window's final observation, for its value)."""
        return observation(self.runner.obs_layout, self.runner.layout,
                           *self.observation_inputs())

    def observation_inputs(self) -> tuple:
        g = self.targets
        n = min(self.t + 1, g.num_frames - 1)
        self.runner.sync_objects(self.objects(n))
        return self.runner.observation_inputs(g.kin_qpos[n], g.kin_joint_vel[n], g.phi[n],
                                              self._camera(n))

    def step(self, action: np.ndarray | None = None, recover: bool = True):
        """Simulate into frame t + 1 with ``action`` (None: the runner's own policy mean);
        the runner's :class:`SimStep`. ``recover``: reset the humanoid after a fall or the
        fail-safe (scoring) or leave it (fine-tuning ends its window)."""
        g = self.targets
        self.t += 1
        t = self.t
        return self.runner.step(g.kin_qpos[t], g.kin_joint_vel[t], g.phi[t], self.objects(t),
                                camera=self._camera(t), action=action, recover=recover)


def observe_all(loops: list[TakeLoop]) -> np.ndarray:
    """(N, dim): :meth:`TakeLoop.observation` of every loop in one pass of the observation
    code over the batch (the same numbers as one at a time)."""
    qpos, qvel, body, phi, objects, kin, prev, vel, fps, head, vio = zip(
        *(lp.observation_inputs() for lp in loops))

    def stack(rows):
        return None if rows[0] is None else np.stack([np.asarray(r, float) for r in rows])

    r = loops[0].runner
    return observations(r.obs_layout, r.layout, stack(qpos), stack(qvel), stack(body),
                        stack(phi), ObjectBatch.from_lists([list(o) for o in objects]),
                        stack(kin), stack(prev), stack(vel), fps[0], stack(head), stack(vio))


def run_take(runner: PolicyRunner, ref: TakeTargets, estimates: dict[str, np.ndarray],
             camera: tuple[np.ndarray, np.ndarray] | None = None,
             object_positions: dict[str, np.ndarray] | None = None):
    """(T, nq) simulated qpos of a take, the number of fall resets and of fail-safe resets.
    ``camera``: see :class:`TakeLoop`. A dict given as ``object_positions`` receives each
    simulated object's (T, 3) positions (NaN before it is in the simulation)."""
    T = ref.num_frames
    track = {} if object_positions is None else object_positions

    def record(t: int) -> None:
        for name, (p, _) in runner.sim.object_poses().items():
            track.setdefault(name, np.full((T, 3), np.nan))[t] = p

    loop = TakeLoop(runner, ref, estimates, camera)
    runner.reset_counts()
    loop.start(0)
    out = [runner.sim.qpos()]
    record(0)
    for t in range(1, T):
        out.append(loop.step().qpos)
        record(t)
    return np.array(out), runner.fall_resets, runner.failsafe_resets
