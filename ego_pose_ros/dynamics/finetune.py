"""`ego_pose finetune`: test-time fine-tuning of the policy on one recording, against its VIO
trajectory (DESIGN.md section 1, stage 3). No ground truth is used.

The camera's VIO pose stands in for the head camera's trajectory. Per control step, against
frame t of the recording:

    r_hp  = exp(-10 |h_p_hat - h_p|^2)            head camera position (m), VIO hat
    r_hq  = exp(-10 |h_q_hat (-) h_q|^2)          head camera orientation (rad)
    r_hv  = exp(-0.1 |h_v_hat - h_v|^2)           head camera linear velocity, camera frame
    r_p'  = exp(-5 sum_j |q_bar_j (-) q_j|^2)     body rotations near the kinematic pose
    r_a   = exp(-1.0 |mu_tilde - mu|^2)           the policy's mean near the pretrained one's
    lambda_t = exp(-0.1 |h_lv_hat - h_lv|^2)      the kinematic pose's head linear velocity
                                                  (camera frame) against VIO's
    r = w_hp r_hp + w_hq r_hq + w_hv r_hv + w_p lambda_t r_p' + w_a (1 - lambda_t) r_a

Weights (ours): head position 0.3, rotation 0.2, velocity 0.1, kinematic 0.2, action 0.2.
``terms`` selects a subset for the ablations (the weights of the others are dropped and the
rest renormalised to sum 1) and ``adaptive_lambda: false`` weights r_p' and r_a without
lambda_t. Episodes are windows of the recording starting at random frames from the kinematic
pose with its velocities, as at test time; they end on a fall, when the head camera strays
more than ``max_head_error_m`` from VIO, or at the horizon. Training is PPO
(dynamics/ppo.py) from the pretrained policy's networks and observation statistics, within
``max_minutes``.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import tempfile
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

from ego_pose_ros.configfile import from_yaml
from ego_pose_ros.dataset.record import head_camera_track
from ego_pose_ros.dynamics import policy as pol
from ego_pose_ros.dynamics import action as act
from ego_pose_ros.dynamics.env import EnvConfig
from ego_pose_ros.humanoid.placement import at_camera, kinematic_state
from ego_pose_ros.dynamics.observation import observation
from ego_pose_ros.dynamics.ppo import PPOConfig, train_ppo
from ego_pose_ros.dynamics.reference import FPS, ground_truth_arrays, local_body_quats
from ego_pose_ros.dynamics.reward import rotation_angle
from ego_pose_ros.dynamics.sim import SceneSim
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.scene.objects import SceneObject

FT_TERMS = ("r_hp", "r_hq", "r_hv", "r_p_kin", "r_a")
HEAD_TERMS = ("r_hp", "r_hq", "r_hv")


@dataclass(frozen=True)
class FinetuneConfig:
    terms: tuple = FT_TERMS
    """The reward terms used (ablations: a subset); their weights are renormalised."""
    adaptive_lambda: bool = True
    """Weight r_p' by lambda_t and r_a by 1 - lambda_t (false: by 1 each)."""
    w_hp: float = 0.3
    w_hq: float = 0.2
    w_hv: float = 0.1
    w_p: float = 0.2
    w_a: float = 0.2
    horizon: int = 60
    """Control steps per episode window (2 s)."""
    max_head_error_m: float = 0.5
    """The episode ends when the head camera is farther than this from VIO."""
    seed: int = 0
    workers: int = 2
    samples_per_iter: int = 2048
    iterations: int = 400
    max_minutes: float = 3.0
    """Wall-clock budget of one fine-tuning run."""
    epochs: int = 5
    minibatch: int = 512
    policy_lr: float = 2e-5
    value_lr: float = 3e-4
    value_warmup_iters: int = 2
    """Iterations that fit the value function to the new reward before the policy moves."""
    checkpoint_every: int = 20
    threads: int = 2

    def __post_init__(self):
        unknown = set(self.terms) - set(FT_TERMS)
        if unknown or not set(self.terms) & set(HEAD_TERMS):
            raise ValueError(f"terms must be a subset of {FT_TERMS} with at least one head "
                             f"term, found {self.terms}")

    @classmethod
    def from_yaml(cls, path: str | Path) -> "FinetuneConfig":
        return from_yaml(cls, path)

    def weights(self) -> dict[str, float]:
        w = {"r_hp": self.w_hp, "r_hq": self.w_hq, "r_hv": self.w_hv, "r_p_kin": self.w_p,
             "r_a": self.w_a}
        total = sum(w[t] for t in self.terms)
        return {t: (w[t] / total if t in self.terms else 0.0) for t in FT_TERMS}

    def ppo(self, pretrained: dict) -> PPOConfig:
        """The optimiser settings; the networks' shape and noise come from the pretrained
        policy."""
        own = {f.name for f in fields(PPOConfig)} & {f.name for f in fields(self)}
        return PPOConfig(**{k: getattr(self, k) for k in own}, variant=pretrained["variant"],
                         hidden=tuple(pretrained["hidden"]),
                         log_std=float(pretrained["log_std"]),
                         wrench_log_std=pretrained.get("config", {}).get("wrench_log_std"),
                         obs_clip=float(pretrained.get("obs_clip", 5.0)))


@dataclass
class RecordingTarget:
    """What fine-tuning needs of one recording, computed from its sensors only."""

    take_id: str
    objects: list[dict]  # descriptions, at the pose where the estimator first put them
    kin_qpos: np.ndarray  # (T, nq)
    kin_joint_vel: np.ndarray  # (T, J)
    phi: np.ndarray  # (T, H)
    kin_local_quat: np.ndarray  # (T, B-1, 4) x y z w
    vio_position: np.ndarray  # (T, 3) camera, world
    vio_quat: np.ndarray  # (T, 4) w x y z
    vio_linear_velocity: np.ndarray  # (T, 3) camera frame
    lam: np.ndarray  # (T,) lambda_t

    @property
    def num_frames(self) -> int:
        return len(self.kin_qpos)

    def save(self, path: Path) -> None:
        arrays = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                  if isinstance(getattr(self, f.name), np.ndarray)}
        np.savez(path, meta=np.array(json.dumps({"take_id": self.take_id,
                                                 "objects": self.objects})), **arrays)

    @classmethod
    def load(cls, path: Path) -> "RecordingTarget":
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in z.files if k != "meta"}
        return cls(meta["take_id"], meta["objects"], **arrays)


def camera_velocity(pos: np.ndarray, mat: np.ndarray, fps: float) -> np.ndarray:
    """Linear velocity (T, 3) in the camera frame by backward differences (frame 0: forward)."""
    v = np.gradient(pos, axis=0) * fps if len(pos) > 1 else np.zeros_like(pos)
    return np.einsum("tji,tj->ti", mat, v)


def build_target(bag: str | Path, kinematic: str | Path | None = None) -> RecordingTarget:
    """PoseReg on the recording's flow, each frame placed on its VIO camera pose (as
    kinematic_node does: kinematic/infer.py, take_targets), the markers' object estimates,
    and lambda_t."""
    from ego_pose_ros.dataset.reader import vio_at_images
    from ego_pose_ros.dynamics.evaluate import marker_tracks
    from ego_pose_ros.humanoid.model import load_model
    from ego_pose_ros.kinematic.evaluate import MeanPoseReference
    from ego_pose_ros.kinematic.flow import flow_sequence
    from ego_pose_ros.kinematic.infer import KinematicEstimator, take_targets
    from ego_pose_ros.ros import recording as rec

    model = load_model()
    layout = JointLayout.from_model(model)
    r = rec.read_recording(bag, images=True)
    if r.images is None or not len(r.images):
        raise rec.RecordingError(f"{bag}: the recording holds no camera images")
    if r.camera is None:
        raise rec.RecordingError(f"{bag}: the recording holds no camera info")
    idx = vio_at_images(r)
    vio_pos, vio_quat = r.vio_position[idx], r.vio_quat_wxyz[idx]
    estimator = KinematicEstimator.from_checkpoint(kinematic, layout)
    start = MeanPoseReference(model, layout, estimator).estimate(vio_pos[:1], vio_quat[:1])[0]
    kin_qpos, states, phi = take_targets(estimator, flow_sequence(r.images), start, vio_pos,
                                         vio_quat)
    kin_local, _ = ground_truth_arrays(model, layout, kin_qpos)
    pos, mat = head_camera_track(model, layout, kin_qpos)
    kin_v = camera_velocity(pos, mat, FPS)
    vio_v = r.vio_linear_velocity[idx]
    lam = np.exp(-0.1 * np.sum((vio_v - kin_v) ** 2, axis=1))
    described = r.info.get("objects", [])
    K = np.asarray(r.camera["K"], float).reshape(3, 3)
    tracks = marker_tracks(described, r.images, K, vio_pos, vio_quat)
    objects = []
    for d in described:
        seen = np.flatnonzero(np.isfinite(tracks[d["name"]][:, 0]))
        if seen.size:
            first = tracks[d["name"]][seen[0]]
            objects.append({**d, "position": [float(v) for v in first[:3]],
                            "yaw": float(first[3])})
    return RecordingTarget(r.info.get("id", Path(bag).name), objects, kin_qpos,
                           states[:, estimator.sl.joint_vel], phi.astype(np.float32),
                           kin_local, vio_pos, vio_quat, vio_v, lam)


class FinetuneEnv(gym.Env):
    """The policy's environment on one recording, rewarded against VIO (no ground truth)."""

    metadata = {"render_modes": []}
    reward_term_names = FT_TERMS

    def __init__(self, target: RecordingTarget, layout: JointLayout, pretrained: dict,
                 config: FinetuneConfig):
        self.target, self.layout, self.config = target, layout, config
        self.weights = config.weights()
        self.obs_layout = pol.obs_layout_from(pretrained)
        physics = EnvConfig.from_dict(pretrained["env_config"])
        self.failsafe = physics.failsafe
        self.sim = SceneSim([SceneObject.from_description(d) for d in target.objects], layout,
                            physics.physics_hz, physics.substeps)
        self.prior = pol.NumpyMLP(pretrained["policy"])
        self.norm = pol.Normaliser(pretrained["obs_mean"].numpy().astype(float),
                                   pretrained["obs_var"].numpy().astype(float),
                                   float(pretrained.get("obs_clip", 5.0)))
        D = self.obs_layout.dim
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (D,), np.float32)
        self.variant = pretrained["variant"]
        self.action_space = gym.spaces.Box(
            -np.inf, np.inf, (act.action_dim(self.variant, layout.num_joints),), np.float32)
        self._mean: np.ndarray | None = None
        self._obs: np.ndarray | None = None
        self._head_prev: np.ndarray | None = None
        self.t = self.end = 0
        self._scratch = mujoco.MjData(self.sim.model)
        self._poses = {o.name: (np.asarray(o.position, float), o.quat_wxyz())
                       for o in self.sim.objects}

    def observe_policy_mean(self, mean: np.ndarray) -> None:
        """The mean of the policy being trained at the current observation (for r_a)."""
        self._mean = np.asarray(mean, float)

    def _observation(self) -> np.ndarray:
        g, t, s = self.target, self.t, self.sim
        nxt = min(t + 1, g.num_frames - 1)
        self._obs = observation(self.obs_layout, self.layout, s.data.qpos[:self.layout.nq],
                                s.data.qvel[:self.layout.nv], s.body_pos(), g.phi[nxt],
                                s.object_states(), g.kin_qpos[nxt], g.kin_qpos[nxt - 1],
                                g.kin_joint_vel[nxt], FPS)
        return self._obs

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        g = self.target
        start = int((options or {}).get("frame", self.np_random.integers(max(g.num_frames - 1,
                                                                             1))))
        self.t, self.end = start, min(start + self.config.horizon, g.num_frames - 1)
        q, v = kinematic_state(self.layout, g.kin_qpos[start],
                               g.kin_qpos[start - 1] if start else None,
                               g.kin_joint_vel[start], FPS)
        q, v = at_camera(self.layout, self.sim.model, self._scratch, q, v,
                         g.vio_position[start], g.vio_quat[start])
        self.sim.reset(q, v, self._poses)
        self._head_prev = self.sim.data.site_xpos[self.layout.head_camera_site].copy()
        return self._observation(), {"frame": start}

    def terms(self) -> dict[str, float]:
        """The fine-tuning terms of the simulated state against frame t (r_a needs the mean
        observed before the step)."""
        L, g, t, d = self.layout, self.target, self.t, self.sim.data
        site = L.head_camera_site
        pos, mat = d.site_xpos[site], d.site_xmat[site].reshape(3, 3)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, d.site_xmat[site])
        vel = mat.T @ ((pos - self._head_prev) * FPS)
        local = local_body_quats(self.sim.model, L, d.xquat)
        out = {
            "r_hp": float(np.exp(-10.0 * np.sum((g.vio_position[t] - pos) ** 2))),
            "r_hq": float(np.exp(-10.0 * float(rotation_angle(
                g.vio_quat[t][[1, 2, 3, 0]], quat[[1, 2, 3, 0]])) ** 2)),
            "r_hv": float(np.exp(-0.1 * np.sum((g.vio_linear_velocity[t] - vel) ** 2))),
            "r_p_kin": float(np.exp(-5.0 * np.sum(rotation_angle(local,
                                                                 g.kin_local_quat[t]) ** 2))),
        }
        if self._mean is None:
            out["r_a"] = 1.0
        else:
            prior = self.prior(self.norm(self._prev_obs.astype(float)))
            out["r_a"] = float(np.exp(-1.0 * np.sum((self._mean - prior) ** 2)))
        return out

    def reward(self, terms: dict[str, float]) -> float:
        w = self.weights
        lam = float(self.target.lam[self.t]) if self.config.adaptive_lambda else None
        r = sum(w[k] * terms[k] for k in HEAD_TERMS)
        r += w["r_p_kin"] * terms["r_p_kin"] * (lam if lam is not None else 1.0)
        r += w["r_a"] * terms["r_a"] * ((1.0 - lam) if lam is not None else 1.0)
        return float(r)

    def step(self, action):
        action = np.asarray(action, float)
        if action.shape != self.action_space.shape or not np.all(np.isfinite(action)):
            raise ValueError(f"expected a finite action of shape {self.action_space.shape}, "
                             f"found shape {action.shape}")
        g = self.target
        self._prev_obs = self._obs
        share = act.wrench_share(self.variant, self.layout, action)
        wrench = None if share is None else act.root_wrench(
            share, self.layout.root_quat(self.sim.data.qpos))
        fell = self.sim.step(act.target_angles(self.variant, self.layout, action,
                                               g.kin_qpos[self.t + 1]), None, wrench)
        self.t += 1
        terms = self.terms()
        self._mean = None
        head = self.sim.data.site_xpos[self.layout.head_camera_site]
        head_error = float(np.linalg.norm(head - g.vio_position[self.t]))
        self._head_prev = head.copy()
        lost = head_error > self.config.max_head_error_m
        L, d = self.layout, self.sim.data
        unsafe = not fell and bool(self.failsafe.triggered(
            L.root_quat(d.qpos[:L.nq]), L.root_quat(g.kin_qpos[self.t]), head,
            g.vio_position[self.t]))
        terminated = fell or lost or unsafe
        truncated = not terminated and self.t >= self.end
        info = {"reward_terms": terms, "fell": fell, "lost": lost, "failsafe": unsafe,
                "head_error_m": head_error,
                "lambda": float(g.lam[self.t]), "frame": self.t}
        return self._observation(), self.reward(terms), terminated, truncated, info


def finetune_env(target_path: str, pretrained_path: str, config: dict) -> FinetuneEnv:
    """A worker's environment (module level, so that it pickles)."""
    from ego_pose_ros.humanoid.model import load_model

    layout = JointLayout.from_model(load_model())
    cfg = FinetuneConfig(**{**config, "terms": tuple(config["terms"])})
    return FinetuneEnv(RecordingTarget.load(Path(target_path)), layout,
                       pol.load(pretrained_path, layout.joint_names), cfg)


def finetune(bag: str | Path, policy: str | Path | None, out: str | Path,
             config: FinetuneConfig = FinetuneConfig(), kinematic: str | Path | None = None,
             log=print, target: RecordingTarget | None = None) -> dict:
    """Fine-tune ``policy`` (default: the shipped one) on the recording ``bag``; write
    ``out`` (a policy checkpoint ``ego_pose run --policy`` takes). ``target``: the
    recording's :func:`build_target`, where the caller already has it (the benchmark's
    ablation tunes one take several times)."""
    policy = Path(policy or pol.DEFAULT_CHECKPOINT)
    pretrained = pol.load(policy)
    if pretrained["variant"] not in act.RESIDUAL_VARIANTS:
        raise ValueError(f"{policy}: fine-tuning needs a residual policy "
                         f"({', '.join(act.RESIDUAL_VARIANTS)}), found "
                         f"{pretrained['variant']!r}")
    if target is None:
        target = build_target(bag, kinematic)
    with tempfile.TemporaryDirectory() as tmp:
        target_path = Path(tmp) / "target.npz"
        target.save(target_path)
        cfg_dict = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config).items()}
        make_env = functools.partial(finetune_env, str(target_path), str(policy), cfg_dict)
        summary = train_ppo(make_env, out, config.ppo(pretrained), pretrained["env_config"],
                            log=log, start_from=pretrained,
                            meta={"finetuned_on": str(bag), "finetune": cfg_dict,
                                  "pretrained": str(policy)})
    return {k: v for k, v in summary.items() if k != "history"} | {
        "take": target.take_id, "frames": target.num_frames,
        "mean_lambda": float(target.lam.mean())}
