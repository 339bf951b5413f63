"""Interaction success per take (DESIGN.md section 2), judged against the true scene.

- sit:   the pelvis is supported by the seat: over the seat (inside its footprint, widened
         by SEAT_MARGIN_M) at a seated height (between the seat and SEAT_CLEARANCE_M above
         it), in at least SIT_FRACTION of the frames where the ground truth's pelvis is.
- push:  the box moved more than PUSH_MIN_M along the direction the true box moved (the true
         box from the first frame to the last; the method's from the first frame it was in its
         simulation, when the marker estimator first saw it, to the last). A method without
         physics (PoseReg) moves no box.
- avoid: no obstacle contact: no frame where a humanoid geom penetrates a (true) obstacle by
         more than CONTACT_TOLERANCE_M.
Other actions (walk) have no interaction: None.

Every estimate is judged in the same true scene, pose by pose (kinematically), so PoseReg,
whose poses no simulator constrains, is held to the same test as the simulated methods.
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from ego_pose_ros.scene.assemble import build_scene
from ego_pose_ros.scene.objects import SceneObject

SEAT_MARGIN_M = 0.05
SEAT_CLEARANCE_M = 0.35
SIT_FRACTION = 0.5
PUSH_MIN_M = 0.1
CONTACT_TOLERANCE_M = 0.01


def _on_seat(chair: SceneObject, pelvis: np.ndarray) -> np.ndarray:
    """(T,) whether each pelvis position is over the seat at a seated height."""
    local = Rotation.from_euler("z", -chair.yaw).apply(np.asarray(pelvis) - chair.position)
    half_d = chair.meta["seat_depth"] / 2 + SEAT_MARGIN_M
    half_w = chair.meta["seat_width"] / 2 + SEAT_MARGIN_M
    h = chair.meta["seat_height"]
    return ((np.abs(local[:, 0]) <= half_d) & (np.abs(local[:, 1]) <= half_w)
            & (local[:, 2] >= h) & (local[:, 2] <= h + SEAT_CLEARANCE_M))


def sit_success(chair: SceneObject, pelvis: np.ndarray, gt_pelvis: np.ndarray) -> bool | None:
    """None when the ground truth never sits."""
    seated = _on_seat(chair, gt_pelvis)
    if not seated.any():
        return None
    return bool(_on_seat(chair, pelvis)[seated].mean() >= SIT_FRACTION)


def push_success(box_positions: np.ndarray | None, gt_box_positions: np.ndarray) -> bool | None:
    """``box_positions``: (T, 3) where the method's box was, NaN in the frames before it was
    in the method's simulation (None: it has none, it never moved); its motion is counted from
    the first frame it was there to the last. None when the true box did not move PUSH_MIN_M."""
    true_move = np.asarray(gt_box_positions)[-1, :2] - np.asarray(gt_box_positions)[0, :2]
    if np.linalg.norm(true_move) <= PUSH_MIN_M:
        return None
    if box_positions is None:
        return False
    b = np.asarray(box_positions, float)
    b = b[np.isfinite(b[:, :2]).all(axis=1)]
    if len(b) < 2:
        return False
    moved = b[-1, :2] - b[0, :2]
    return bool(moved @ (true_move / np.linalg.norm(true_move)) > PUSH_MIN_M)


class ObstacleContact:
    """The humanoid posed frame by frame among the true obstacles; the deepest penetration."""

    def __init__(self, obstacles: list[SceneObject], nq: int):
        self.model, layout = build_scene(obstacles)
        self.data = mujoco.MjData(self.model)
        self.nq = nq
        self.humanoid = set(layout.humanoid_geom_ids.tolist())
        self.obstacles = set(layout.geom_ids.tolist())

    def depth(self, qpos: np.ndarray) -> float:
        """The deepest humanoid-obstacle penetration (m, >= 0) of one pose."""
        self.data.qpos[:self.nq] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)
        worst = 0.0
        for c in self.data.contact[:self.data.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            if (g1 in self.humanoid and g2 in self.obstacles) or \
                    (g2 in self.humanoid and g1 in self.obstacles):
                worst = max(worst, float(-c.dist))
        return worst


def avoid_success(obstacles: list[SceneObject], qpos: np.ndarray) -> bool | None:
    if not obstacles:
        return None
    contact = ObstacleContact(obstacles, qpos.shape[1])
    return bool(max(contact.depth(q) for q in qpos) <= CONTACT_TOLERANCE_M)


def interaction_success(action: str, objects: list[SceneObject], qpos: np.ndarray,
                        gt_qpos: np.ndarray, box_positions: dict[str, np.ndarray] | None,
                        gt_box_positions: dict[str, np.ndarray]) -> bool | None:
    """The success of one take's estimate ``qpos`` (T, nq) for its ``action``. ``objects``:
    the true scene (poses of frame 0); ``box_positions``: where the method's movable objects
    were per frame (None for a method without physics); ``gt_box_positions``: where they
    truly were."""
    if action == "sit":
        chairs = [o for o in objects if o.kind == "chair"]
        return sit_success(chairs[0], qpos[:, :3], gt_qpos[:, :3]) if chairs else None
    if action == "push":
        boxes = [o for o in objects if o.kind == "box"]
        if not boxes:
            return None
        name = boxes[0].name
        # a box the marker estimator never saw is not in the method's simulation: it has none
        return push_success(None if box_positions is None else box_positions.get(name),
                            gt_box_positions[name])
    if action == "avoid":
        return avoid_success([o for o in objects if o.kind == "obstacle"], qpos)
    return None
