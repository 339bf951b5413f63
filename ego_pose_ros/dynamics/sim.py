"""The simulated scene of a take: the humanoid under PD control among the take's objects.

Chairs and obstacles are fixed bodies, where the scene was built until :meth:`SceneSim.place_fixed`
moves one (the estimate of an object the camera nears: dynamics/objects.py); a box is a free
body that the humanoid can push. Used by the training environment (objects where they truly are) and by
the inference runner (objects where the object-pose estimator put them).
"""

from __future__ import annotations

import mujoco
import numpy as np

from ego_pose_ros.dynamics.balance import BalanceFeedback, BalanceGains
from ego_pose_ros.dynamics.observation import ObjectState
from ego_pose_ros.dynamics.tracking import PDTracker
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.scene.assemble import build_scene
from ego_pose_ros.scene.objects import SceneObject

# solref's time constant (s) of every contact as the scene is built: MuJoCo's default
MUJOCO_CONTACT_TIMECONST = 0.02
# the largest floor margin SceneSim takes (m): beyond a centimetre an unloaded sole would rest
# visibly above the floor
MAX_FLOOR_MARGIN_M = 0.01
# a geom's sliding friction as the scene is built: MuJoCo's default
MUJOCO_FRICTION = 1.0


def _bounding_box(obj: SceneObject) -> tuple[np.ndarray, np.ndarray]:
    lo = np.min([np.subtract(p.centre, p.half) for p in obj.parts], axis=0)
    hi = np.max([np.add(p.centre, p.half) for p in obj.parts], axis=0)
    return (lo + hi) / 2, (hi - lo) / 2


class SceneSim:
    """``physics_hz`` and ``substeps``: the physics step (1 / physics_hz s) and how many make one
    30 Hz control step (substeps / physics_hz must be 1/30 s)."""

    def __init__(self, objects: list[SceneObject], layout: JointLayout,
                 physics_hz: float = 150.0, substeps: int = 5,
                 model_from: "SceneSim | None" = None,
                 contact_timeconst: float = MUJOCO_CONTACT_TIMECONST,
                 box_friction: float = MUJOCO_FRICTION, floor_margin: float = 0.0):
        """``model_from``: a simulation of the same scene whose (read-only) model this one
        shares, with its own state; building a scene's model costs 16 ms and 2.3 MB, its
        state 1 ms and 0.6 MB. ``contact_timeconst``: solref's time constant (s) of every
        contact, at least two physics steps (the stiffest contact MuJoCo keeps stable; below
        that it would clamp it). ``box_friction``: the sliding friction of every movable
        object's geoms, which take precedence (MuJoCo's geom priority) in each contact they
        make, with the floor and with the hands. ``floor_margin`` (m): the floor geom's contact
        margin, the distance above the plane where its contacts start to push (MuJoCo's
        geom margin; 0, as built, by default): a soft contact pushes only once it has sunk,
        so a loaded sole sits that much less deep in the floor, and an unloaded one rests up
        to that much above it."""
        if abs(substeps / physics_hz - 1 / 30) > 1e-9:
            raise ValueError(f"{substeps} substeps at {physics_hz} Hz make a control step of "
                             f"{substeps / physics_hz:.4f} s; expected 1/30 s")
        if contact_timeconst < 2.0 / physics_hz - 1e-12:
            raise ValueError(f"contact_timeconst must be at least two physics steps "
                             f"({2.0 / physics_hz:.5f} s at {physics_hz:g} Hz), found "
                             f"{contact_timeconst:g} s")
        if not box_friction > 0:
            raise ValueError(f"box_friction must be > 0, found {box_friction!r}")
        if not 0.0 <= floor_margin <= MAX_FLOOR_MARGIN_M:
            raise ValueError(f"floor_margin must be within [0, {MAX_FLOOR_MARGIN_M}] m, found "
                             f"{floor_margin!r}")
        self.objects = list(objects)
        self.layout = layout
        if model_from is not None:
            if (model_from.names != self.names or model_from.tracker.substeps != substeps
                    or model_from.model.opt.timestep != 1.0 / physics_hz
                    or model_from.contact_timeconst != contact_timeconst
                    or model_from.box_friction != box_friction
                    or model_from.floor_margin != floor_margin):
                raise ValueError("model_from must simulate the same objects at the same rate "
                                 "with the same contacts")
            self.model, self.object_layout = model_from.model, model_from.object_layout
        else:
            self.model, self.object_layout = build_scene(self.objects)
            self.model.opt.timestep = 1.0 / physics_hz
            self.model.geom_solref[:, 0] = contact_timeconst
            if box_friction != MUJOCO_FRICTION:  # else the scene as built, bit for bit
                movable = [self.object_layout.body_ids[i] for i, o in enumerate(self.objects)
                           if o.movable]
                geoms = np.isin(self.model.geom_bodyid, movable)
                self.model.geom_friction[geoms, 0] = box_friction
                self.model.geom_priority[geoms] = 1
            if floor_margin:  # else the scene as built, bit for bit
                self.model.geom_margin[self.model.geom("floor").id] = floor_margin
        self.contact_timeconst, self.box_friction = contact_timeconst, box_friction
        self.floor_margin = floor_margin
        self.tracker = PDTracker(self.model, layout, substeps, servo=True)
        self.data = self.tracker.data
        self._boxes = [_bounding_box(o) for o in self.objects]
        self._pelvis = self.model.body("pelvis").id
        self._balance: BalanceFeedback | None = None  # made on the first balanced step
        # where each fixed object is (position, yaw), as built or last placed
        self.fixed_poses = {o.name: (np.asarray(o.position, float).copy(), float(o.yaw))
                            for o in self.objects if not o.movable}

    @classmethod
    def for_config(cls, objects: list[SceneObject], layout: JointLayout, config,
                   model_from: "SceneSim | None" = None) -> "SceneSim":
        """The scene simulated with an EnvConfig's physics (rate, substeps, contacts)."""
        return cls(objects, layout, config.physics_hz, config.substeps, model_from,
                   config.contact_timeconst, config.box_friction, config.floor_margin)

    def place_fixed(self, obj: SceneObject) -> None:
        """Move the fixed object ``obj.name`` to ``obj``'s position and yaw. The model is this
        simulation's own (a runner's: not one shared with ``model_from``), since a fixed
        body's place is part of the model."""
        b = self.object_layout.body_ids[self.names.index(obj.name)]
        self.model.body_pos[b] = obj.position
        self.model.body_quat[b] = obj.quat_wxyz()
        self.fixed_poses[obj.name] = (np.asarray(obj.position, float).copy(), float(obj.yaw))
        mujoco.mj_kinematics(self.model, self.data)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.objects)

    @property
    def dt(self) -> float:
        return self.tracker.dt

    def reset(self, qpos: np.ndarray, qvel: np.ndarray | None = None,
              object_poses: dict[str, tuple[np.ndarray, np.ndarray]] | None = None) -> None:
        """The humanoid's state, and where each free object is (at rest; one not in
        ``object_poses`` stays where it is). Everything else starts afresh (mj_resetData:
        time, forces, the solver's warm start), so that a reset's future does not depend on
        what the simulation did before it."""
        d = self.data
        free = self.object_layout.free_qpos
        kept = {name: d.qpos[adr:adr + 7].copy() for name, adr in free.items()}
        mujoco.mj_resetData(self.model, d)
        for name, adr in free.items():
            if object_poses and name in object_poses:
                pos, quat = object_poses[name]
                d.qpos[adr:adr + 3] = pos
                d.qpos[adr + 3:adr + 7] = quat
            else:
                d.qpos[adr:adr + 7] = kept[name]
        self.tracker.reset(qpos, qvel)

    def step(self, target_angles: np.ndarray, target_velocities: np.ndarray | None = None,
             root_wrench: np.ndarray | None = None,
             balance: tuple[BalanceGains, np.ndarray, np.ndarray] | None = None) -> bool:
        """One control step of PD tracking (``target_velocities``: optional velocity
        feed-forward; ``root_wrench``: a world force (N) and torque (N m) on the pelvis held
        through the step, the residual force of ours_rfc; ``balance``: gains and the target
        state (qpos, qvel) of :mod:`~ego_pose_ros.dynamics.balance`'s feedback); True when the
        humanoid has fallen."""
        self.data.xfrc_applied[self._pelvis] = 0.0 if root_wrench is None else root_wrench
        if balance is None:
            self.tracker.step(target_angles, target_velocities)
        else:
            gains, ref_qpos, ref_qvel = balance
            if self._balance is None or self._balance.gains != gains:
                self._balance = BalanceFeedback(self.model, self.layout, gains)
            self.tracker.step_balanced(target_angles, target_velocities, self._balance,
                                       ref_qpos, ref_qvel)
        mujoco.mj_kinematics(self.model, self.data)
        return self.tracker.fallen()

    def qpos(self) -> np.ndarray:
        return self.tracker.humanoid_qpos()

    def qvel(self) -> np.ndarray:
        return self.tracker.humanoid_qvel()

    def body_pos(self) -> np.ndarray:
        return self.data.xpos[self.layout.body_ids]

    def head_camera_state(self) -> np.ndarray:
        """(9,) the simulated head camera: position, optical axis (world) and linear velocity
        (world; as MuJoCo last computed the velocities, at the start of the last physics
        substep)."""
        site = self.layout.head_camera_site
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, site, vel, 0)
        return np.concatenate([self.data.site_xpos[site],
                               self.data.site_xmat[site].reshape(3, 3)[:, 2], vel[3:]])

    def body_quat(self) -> np.ndarray:
        return self.data.xquat[self.layout.body_ids]

    def object_poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        return {n: (self.data.xpos[b].copy(), self.data.xquat[b].copy())
                for n, b in zip(self.object_layout.names, self.object_layout.body_ids)}

    def object_states(self) -> list[ObjectState]:
        out = []
        for obj, (centre, half), b in zip(self.objects, self._boxes, self.object_layout.body_ids):
            R = self.data.xmat[b].reshape(3, 3)
            out.append(ObjectState(obj.kind, self.data.xpos[b] + R @ centre,
                                   float(np.arctan2(R[1, 0], R[0, 0])), half))
        return out
