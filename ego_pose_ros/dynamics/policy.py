"""The physics policy: networks, checkpoint, and the inference API the node uses.

pi(a | s) is a Gaussian with a fixed diagonal covariance (log std LOG_STD for every hinge) and
an MLP mean; the value function is a second MLP. The mean's output layer starts at zero, so an
untrained residual policy is exactly PD tracking of the kinematic pose.

Inference (no ROS inside)::

    runner = PolicyRunner.from_checkpoint(path)       # or PolicyRunner(None): zero residual
    runner.reset(initial_qpos, objects)               # objects: SceneObjects, estimated poses
    out = runner.step(kin_qpos, kin_joint_vel, phi, objects)
    out.qpos, out.body_pos, out.body_quat, out.object_poses, out.reset

A fall (head under 0.6 m, or pelvis under 0.3 m) or the fail-safe (dynamics/failsafe.py: root
tilt against the kinematic pose, head camera against VIO, the environment's rule) resets the
humanoid to the kinematic pose of that frame; ``runner.fall_resets`` counts the falls,
``runner.failsafe_resets`` the fail-safe's resets.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ego_pose_ros.checkpoint import CheckpointError, load_checked
from ego_pose_ros.dynamics import action as act
from ego_pose_ros.dynamics.balance import BalanceGains
from ego_pose_ros.dynamics.config import EnvConfig
from ego_pose_ros.dynamics.observation import ObservationLayout, observation, vio_camera
from ego_pose_ros.dynamics.sim import SceneSim
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.humanoid.placement import kinematic_state
from ego_pose_ros.scene.objects import SceneObject

FPS = 30.0  # the camera's frame rate: one control step per image

FORMAT = "ego_pose_ros/policy"
VERSION = 1
REQUIRED = ("format", "version", "variant", "obs_layout", "joint_names", "hidden", "log_std",
            "policy", "value", "obs_mean", "obs_var", "env_config")
CHECKPOINT_DIR = Path(__file__).resolve().parents[1] / "checkpoints"
# the seed's method (the residual on the kinematic pose, no VIO in its state): the
# benchmark's "ours" row
OURS_CHECKPOINT = CHECKPOINT_DIR / "policy_ours.pt"
# what the physics node, `ego_pose run` and fine-tuning use unless told otherwise: the best
# shipped policy (ours with residual root forces and VIO in its state, on the stiffer floor
# with a box that slides, under a 0.7 m head test, trained on on the body with the glutes
# with a sharper root orientation term, then on a 2 mm floor margin with a smoothness term;
# its card says how it compares)
DEFAULT_CHECKPOINT = CHECKPOINT_DIR / "policy_ours_rfc_vio_box_glutes_smooth.pt"


def mlp(inputs: int, hidden: tuple[int, ...], outputs: int) -> nn.Sequential:
    layers, width = [], inputs
    for h in hidden:
        layers += [nn.Linear(width, h), nn.ReLU()]
        width = h
    layers.append(nn.Linear(width, outputs))
    return nn.Sequential(*layers)


class PolicyNet(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.mean = mlp(obs_dim, hidden, act_dim)
        nn.init.zeros_(self.mean[-1].weight)
        nn.init.zeros_(self.mean[-1].bias)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.mean(obs)


class ValueNet(nn.Module):
    def __init__(self, obs_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.v = mlp(obs_dim, hidden, 1)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.v(obs).squeeze(-1)


class NumpyMLP:
    """The policy mean evaluated with numpy (the rollout workers' and the node's fast path).

    ``dtype``: float64 at test time (the node, evaluation, fine-tuning's prior), float32 in
    the rollout workers, where it is the torch network's own precision and the matrix
    products take half the time (the observations are float32 too: a float64 input would
    make numpy cast the weights and multiply in float64)."""

    def __init__(self, state_dict: dict, dtype=np.float64):
        keys = sorted({k.rsplit(".", 1)[0] for k in state_dict}, key=lambda k: int(k.split(".")[-1]))
        self.layers = [(np.ascontiguousarray(np.asarray(state_dict[f"{k}.weight"], dtype).T),
                        np.asarray(state_dict[f"{k}.bias"], dtype)) for k in keys]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        for i, (w, b) in enumerate(self.layers):
            x = x @ w + b
            if i < len(self.layers) - 1:
                x = np.maximum(x, 0.0)
        return x


@dataclass
class Normaliser:
    mean: np.ndarray
    var: np.ndarray
    clip: float = 5.0

    def __post_init__(self):
        self._scale = np.sqrt(self.var + 1e-8)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.clip((obs - self.mean) / self._scale, -self.clip, self.clip)

    def apply_(self, obs: np.ndarray) -> np.ndarray:
        """The same numbers as calling it, written into ``obs`` (a float64 array) instead of
        three temporaries: the trainer normalises two 4,096 x 511 batches per iteration."""
        obs -= self.mean
        obs /= self._scale
        return np.clip(obs, -self.clip, self.clip, out=obs)


def obs_layout_from(payload: dict) -> ObservationLayout:
    d = payload["obs_layout"]
    return ObservationLayout(d["variant"], d["num_joints"], d["num_bodies"], d["phi_dim"],
                             bool(d.get("root_target", False)), bool(d.get("vio_head", False)))


def load(path: str | Path, joint_names: tuple[str, ...] | None = None) -> dict:
    """Load and check a policy checkpoint (``torch.load(weights_only=True)``)."""
    path = Path(path)
    payload = load_checked(path, FORMAT, VERSION, REQUIRED, joint_names, "policy checkpoint")
    layout = obs_layout_from(payload)
    want = layout.dim
    first = payload["policy"]["mean.0.weight"].shape[1]
    if first != want or payload["obs_mean"].shape != (want,):
        raise CheckpointError(f"{path}: the policy takes {first} inputs, its observation "
                              f"layout has {want}")
    return payload


def networks(payload: dict) -> tuple[NumpyMLP, Normaliser]:
    """The policy mean and observation normaliser of a checkpoint's payload, for inference."""
    return NumpyMLP(payload["policy"]), Normaliser(payload["obs_mean"].numpy().astype(float),
                                                   payload["obs_var"].numpy().astype(float),
                                                   float(payload.get("obs_clip", 5.0)))


@dataclass
class SimStep:
    qpos: np.ndarray  # (nq,) simulated humanoid, world
    qvel: np.ndarray  # (nv,)
    body_pos: np.ndarray  # (B, 3) every humanoid body, world
    body_quat: np.ndarray  # (B, 4) w x y z
    object_poses: dict[str, tuple[np.ndarray, np.ndarray]]  # simulated objects, world
    reset: bool  # the humanoid fell, or the fail-safe fired (and it was reset to the kinematic pose)
    fell: bool = False  # the reset was a physical fall


class PolicyRunner:
    """The policy driving the simulated humanoid frame by frame (or, without a checkpoint,
    plain PD tracking of the kinematic pose: the zero-residual controller)."""

    MAX_SCENES = 8  # scenes kept per runner (each about 0.6 MB)

    def __init__(self, payload: dict | None, layout: JointLayout | None = None,
                 env_config: EnvConfig | None = None, balance: BalanceGains | None = None):
        """``balance``: without a checkpoint only, PD tracking with the balance feedback of
        dynamics/balance.py toward the target state and the target velocities as feed-forward
        (the benchmark's ground_truth row); a policy runs on the plain PD it was trained on."""
        if balance is not None and payload is not None:
            raise ValueError("balance feedback is for PD tracking without a policy; a policy "
                             "runs on the plain PD tracking it was trained on")
        self.balance = balance
        self.layout = layout or JointLayout.from_model(load_model())
        self.payload = payload
        if env_config is None:
            env_config = (EnvConfig.from_dict(payload["env_config"]) if payload is not None
                          else EnvConfig())
        self.env_config = env_config
        if payload is None:
            self.variant = "zero_residual"
            self.obs_layout = None
            self.mean = None
        else:
            self.variant = payload["variant"]
            self.obs_layout = obs_layout_from(payload)
            self.mean, self.norm = networks(payload)
        self.sim: SceneSim | None = None
        self._scenes: dict[tuple, SceneSim] = {}
        self.fall_resets = 0
        self.failsafe_resets = 0
        self.force_N_sum = self.torque_Nm_sum = 0.0  # ours_rfc's root help, summed over steps
        self.steps = 0
        self._kin_prev: np.ndarray | None = None
        self._camera_prev: np.ndarray | None = None  # the last frame's VIO camera position

    def use_weights(self, mean: NumpyMLP, norm: Normaliser) -> None:
        """Act with these networks from the next step on (online adaptation's new weights,
        of this runner's variant and observation layout: :func:`networks`); the simulation
        goes on as it is."""
        if self.mean is None:
            raise RuntimeError("a zero-residual runner has no policy to replace")
        if norm.mean.shape != self.norm.mean.shape:
            raise ValueError(f"expected weights for {self.norm.mean.shape[0]} observations, "
                             f"found {norm.mean.shape[0]}")
        self.mean, self.norm = mean, norm

    def reset_counts(self) -> None:
        """Zero the falls, fail-safe resets and root-force sums (a new take)."""
        self.fall_resets = self.failsafe_resets = self.steps = 0
        self.force_N_sum = self.torque_Nm_sum = 0.0

    @property
    def mean_force_N(self) -> float:
        """Mean |root force| per control step (ours_rfc; 0 for the other variants)."""
        return self.force_N_sum / self.steps if self.steps else 0.0

    @property
    def mean_torque_Nm(self) -> float:
        return self.torque_Nm_sum / self.steps if self.steps else 0.0

    @classmethod
    def from_checkpoint(cls, path: str | Path | None = None,
                        layout: JointLayout | None = None) -> "PolicyRunner":
        layout = layout or JointLayout.from_model(load_model())
        return cls(load(path or DEFAULT_CHECKPOINT, layout.joint_names), layout)

    @staticmethod
    def _poses(objects: list[SceneObject]) -> dict:
        return {o.name: (np.asarray(o.position, float), o.quat_wxyz()) for o in objects}

    def _scene(self, objects: list[SceneObject]) -> SceneSim:
        """The simulation of a scene with these objects where they are: made once (a model
        takes about 40 ms to compile, most of a fine-tuning episode) and kept for the
        runner's next reset or rebuild into the same scene (a reset does not depend on what
        the simulation did before: SceneSim.reset)."""
        key = tuple(repr(o) for o in objects)
        sim = self._scenes.pop(key, None)
        if sim is None:
            sim = SceneSim.for_config(objects, self.layout, self.env_config)
        self._scenes[key] = sim  # the latest last
        while len(self._scenes) > self.MAX_SCENES:
            del self._scenes[next(iter(self._scenes))]
        return sim

    def reset(self, initial_qpos: np.ndarray, objects: list[SceneObject] | None = None,
              initial_qvel: np.ndarray | None = None, camera=None) -> None:
        """Start from ``initial_qpos``, the frame's kinematic target as it comes: placed on
        VIO upstream, by the one placement function (:func:`at_camera`, through
        ``kinematic.infer.take_targets`` and kinematic_node), never a second time here.
        ``camera``: the frame's VIO camera pose (the next step's VIO velocity starts
        from it)."""
        objects = list(objects or [])
        self.sim = self._scene(objects)
        self._place_fixed(objects)  # a kept scene's fixed objects may have moved since
        q = self.layout.check_qpos(initial_qpos)
        v = np.zeros(self.layout.nv) if initial_qvel is None else np.asarray(initial_qvel, float)
        self.sim.reset(q, v, self._poses(objects))
        self._kin_prev = np.asarray(initial_qpos, float).copy()
        self._camera_prev = None if camera is None else np.asarray(camera[0], float).copy()

    def sync_objects(self, objects: list[SceneObject]) -> None:
        """Bring the objects the simulation holds in line with ``objects``: an object seen
        for the first time enters it, a fixed object placed elsewhere moves there (a box
        stays where the simulation has it)."""
        if {o.name for o in objects} != set(self.sim.names):
            self._rebuild(list(objects))
        else:
            self._place_fixed(objects)

    def _place_fixed(self, objects: list[SceneObject]) -> None:
        for o in objects:
            pose = self.sim.fixed_poses.get(o.name)
            if pose is not None and (o.yaw != pose[1] or not np.array_equal(o.position,
                                                                             pose[0])):
                self.sim.place_fixed(o)

    def _rebuild(self, objects: list[SceneObject]) -> None:
        """An object seen for the first time: the scene again with it, the humanoid and the
        objects already simulated keeping their state."""
        old = self.sim
        qpos, qvel = old.qpos(), old.qvel()
        kept = old.object_poses()
        poses = self._poses(objects)
        poses.update({n: p for n, p in kept.items() if n in poses})
        self.sim = self._scene(objects)
        self._place_fixed(objects)
        self.sim.reset(qpos, qvel, poses)

    def observation(self, kin_qpos: np.ndarray, kin_joint_vel: np.ndarray,
                    phi: np.ndarray, camera=None) -> np.ndarray:
        """s_t (raw, before normalisation) for the step into the frame whose kinematic target
        is ``kin_qpos`` and whose VIO camera pose is ``camera`` (position, quaternion)."""
        return observation(self.obs_layout, self.layout,
                           *self.observation_inputs(kin_qpos, kin_joint_vel, phi, camera))

    def observation_inputs(self, kin_qpos: np.ndarray, kin_joint_vel: np.ndarray,
                           phi: np.ndarray, camera=None) -> tuple:
        """What :func:`observation` takes after the layouts, for this state (a batch of
        runners stacks them: dynamics/loop.py, observe_all)."""
        s = self.sim
        head = vio = None
        if self.obs_layout.vio_dim:
            head = s.head_camera_state()
            if camera is not None:
                vio = vio_camera(camera[0], camera[1], self._camera_prev, FPS)
        return (s.data.qpos[:self.layout.nq].copy(), s.data.qvel[:self.layout.nv].copy(),
                s.body_pos(), phi, s.object_states(), kin_qpos, self._kin_prev, kin_joint_vel,
                FPS, head, vio)

    def action(self, kin_qpos: np.ndarray, kin_joint_vel: np.ndarray,
               phi: np.ndarray, camera=None) -> np.ndarray:
        if self.mean is None:
            return np.zeros(self.layout.num_joints)
        return self.mean(self.norm(self.observation(kin_qpos, kin_joint_vel, phi, camera)
                                   .astype(float)))

    def reset_state(self, kin_qpos: np.ndarray, kin_joint_vel: np.ndarray | None,
                    kin_prev: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """The state the fail-safe resets to: the kinematic pose (placed upstream, as in
        :meth:`reset`), moving with the kinematic velocities (root by finite difference from
        the previous frame), as training starts episodes from a pose with its velocity."""
        return kinematic_state(self.layout, kin_qpos, kin_prev, kin_joint_vel,
                               1.0 / self.sim.dt)

    def step(self, kin_qpos: np.ndarray, kin_joint_vel: np.ndarray, phi: np.ndarray,
             objects: list[SceneObject] | None = None, camera=None,
             action: np.ndarray | None = None, recover: bool = True) -> SimStep:
        """One frame. ``camera``: the head camera's VIO pose of the frame (position,
        quaternion w x y z), which the fail-safe checks the simulated head camera against.
        ``action``: applied instead of the policy's mean (fine-tuning samples its own).
        ``recover`` false: a fall or the fail-safe is reported (``SimStep.reset``) and the
        humanoid left as it is (fine-tuning ends its window there)."""
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        kin_qpos = self.layout.check_qpos(kin_qpos)
        if objects is not None:
            self.sync_objects(objects)
        a = self.action(kin_qpos, kin_joint_vel, phi, camera) if action is None else \
            np.asarray(action, float)
        variant = "ours" if self.variant == "zero_residual" else self.variant
        share = act.wrench_share(variant, self.layout, a)
        wrench = None if share is None else act.root_wrench(
            share, self.layout.root_quat(self.sim.data.qpos))
        if wrench is not None:
            self.force_N_sum += float(np.linalg.norm(wrench[:3]))
            self.torque_Nm_sum += float(np.linalg.norm(wrench[3:]))
        self.steps += 1
        feedback = feedforward = None
        if self.balance is not None:
            feedback = (self.balance, *kinematic_state(self.layout, kin_qpos, self._kin_prev,
                                                       kin_joint_vel, 1.0 / self.sim.dt))
            feedforward = kin_joint_vel
        fell = self.sim.step(act.target_angles(variant, self.layout, a, kin_qpos,
                                               self.env_config.action_ref), feedforward, wrench,
                             feedback)
        L, d = self.layout, self.sim.data
        unsafe = not fell and bool(self.env_config.failsafe.triggered(
            L.root_quat(d.qpos[:L.nq]), L.root_quat(kin_qpos),
            d.site_xpos[L.head_camera_site], None if camera is None else camera[0]))
        if fell or unsafe:
            self.fall_resets += int(fell)
            self.failsafe_resets += int(unsafe)
            if recover:
                q, v = self.reset_state(kin_qpos, kin_joint_vel, self._kin_prev)
                self.sim.reset(q, v, self.sim.object_poses())
        self._kin_prev = kin_qpos.copy()
        self._camera_prev = None if camera is None else np.asarray(camera[0], float).copy()
        return SimStep(self.sim.qpos(), self.sim.qvel(), self.sim.body_pos().copy(),
                       self.sim.body_quat().copy(), self.sim.object_poses(), fell or unsafe,
                       fell)
