"""`ego_pose finetune`: test-time fine-tuning of the policy on one recording, against its VIO
trajectory (DESIGN.md section 1, stage 3). No ground truth is used.

The camera's VIO pose stands in for the head camera's trajectory. Per control step, against
frame t of the recording:

    r_hp  = exp(-10 |h_p_hat - h_p|^2)            head camera position (m), VIO hat
    r_hq  = exp(-10 |h_q_hat (-) h_q|^2)          head camera orientation (rad)
    r_hv  = exp(-0.1 |h_v_hat - h_v|^2)           head camera linear velocity, camera frame
    r_p'  = exp(-5 sum_j |q_bar_j (-) q_j|^2)     body rotations near the kinematic pose
    r_a   = exp(-1.0 |mu_tilde - mu|^2)           the policy's mean near the pretrained one's
    lambda_t = exp(-k_lambda |h_lv_hat - h_lv|^2) the regressor's own head linear velocity
                                                  (camera frame, its dead-reckoned pose)
                                                  against VIO's
    r = w_hp r_hp + w_hq r_hq + w_hv r_hv + w_p lambda_t r_p' + w_a (1 - lambda_t) r_a

(ours_rfc keeps its force term: (1 - RFC_WEIGHT) r + RFC_WEIGHT r_rfc.) Weights (ours): head
position 0.3, rotation 0.2, velocity 0.1, kinematic 0.2, action 0.2. lambda_t says how far the
regressor's motion agrees with VIO's: where it does, the body should stay near the kinematic
pose; where it does not, near what the pretrained policy would do. The seed's k_lambda = 0.1
makes lambda_t about 1 for any gap under 0.5 m/s; ``lambda_scale`` is measured on the data
instead (``ego_pose finetune-lambda``: the distribution of the gap per action). The kinematic
pose the body follows is VIO-placed every frame, so its own head moves as VIO does: the gap
is measured on the regressor's dead-reckoned pose, the motion the regressor itself predicts.

``terms`` selects a subset for the ablations (the weights of the others are dropped and the
rest renormalised to sum 1) and ``adaptive_lambda: false`` weights r_p' and r_a without
lambda_t. Episodes are windows of the recording run in the loop that scores it
(dynamics/loop.py: the same kinematic targets, start state, objects as they are seen and
fail-safe), from random frames; they end on a fall, the fail-safe, the head camera more than
``max_head_error_m`` from VIO, or at the horizon. Training is PPO (dynamics/ppo.py) from the
pretrained policy's networks and observation statistics, ``envs_per_worker`` windows stepped
together per worker, until the reward stops rising (``plateau_iters``) or ``max_minutes``.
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
from ego_pose_ros.dynamics import action as act
from ego_pose_ros.dynamics import policy as pol
from ego_pose_ros.dynamics import reward as rw
from ego_pose_ros.dynamics.env import same_step_autoreset
from ego_pose_ros.dynamics.loop import TakeLoop, observe_all
from ego_pose_ros.dynamics.ppo import PPOConfig, train_ppo
from ego_pose_ros.dynamics.reference import FPS, ground_truth_arrays, local_body_quats
from ego_pose_ros.dynamics.reward import rotation_angle
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.placement import place_on_cameras

FT_TERMS = ("r_hp", "r_hq", "r_hv", "r_p_kin", "r_a")
HEAD_TERMS = ("r_hp", "r_hq", "r_hv")
SEED_LAMBDA_SCALE = 0.1  # the seed's k_lambda, (s/m)^2
# measured: `ego_pose finetune-lambda --data datasets/bench250 --split train` gives a median
# gap of 0.041 (m/s)^2 over the 37,093 training frames (sit 0.022, push 0.036, walk 0.052,
# avoid 0.054); k = ln 2 / 0.041 = 17 puts lambda_t at 0.5 on the median frame, 0.92 on the
# 10th percentile and 0.05 on the 90th, where the seed's 0.1 gives 0.99 on average
MEASURED_LAMBDA_SCALE = 17.0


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
    lambda_scale: float = MEASURED_LAMBDA_SCALE
    """k_lambda of lambda_t = exp(-k_lambda |gap|^2), (s/m)^2 (the seed's: 0.1)."""
    seed: int = 0
    workers: int = 2
    envs_per_worker: int = 8
    """Windows of the take each worker steps together."""
    samples_per_iter: int = 2048
    iterations: int = 400
    max_minutes: float = 3.0
    """Wall-clock budget of one fine-tuning run."""
    plateau_iters: int = 10
    """Stop when the reward of the last this many iterations is within ``plateau_tol`` of
    the this many before (PPOConfig; 0: the budget alone)."""
    plateau_tol: float = 0.002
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
    """What fine-tuning needs of one recording, computed from its sensors only; the loop's
    targets (dynamics/loop.py), so that the take is tuned and scored on the same arrays."""

    take_id: str
    objects: list[dict]  # descriptions as the recording gives them
    tracks: dict[str, np.ndarray]  # name -> (T, 4) marker estimate: position, yaw (NaN: unseen)
    kin_qpos: np.ndarray  # (T, nq), each frame placed on VIO
    kin_joint_vel: np.ndarray  # (T, J)
    phi: np.ndarray  # (T, H)
    kin_local_quat: np.ndarray  # (T, B-1, 4) x y z w
    vio_position: np.ndarray  # (T, 3) camera, world
    vio_quat: np.ndarray  # (T, 4) w x y z
    vio_linear_velocity: np.ndarray  # (T, 3) camera frame
    velocity_gap: np.ndarray  # (T,) |h_lv_hat - h_lv|^2, (m/s)^2: the regressor against VIO

    @property
    def num_frames(self) -> int:
        return len(self.kin_qpos)

    def lam(self, scale: float = SEED_LAMBDA_SCALE) -> np.ndarray:
        """lambda_t of every frame (T,)."""
        return np.exp(-scale * self.velocity_gap)

    def save(self, path: Path) -> None:
        arrays = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                  if isinstance(getattr(self, f.name), np.ndarray)}
        arrays.update({f"track/{n}": v for n, v in self.tracks.items()})
        np.savez(path, meta=np.array(json.dumps({"take_id": self.take_id,
                                                 "objects": self.objects})), **arrays)

    @classmethod
    def load(cls, path: Path) -> "RecordingTarget":
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
            tracks = {k.split("/", 1)[1]: z[k] for k in z.files if k.startswith("track/")}
            arrays = {k: z[k] for k in z.files if k != "meta" and not k.startswith("track/")}
        return cls(meta["take_id"], meta["objects"], tracks, **arrays)


def camera_velocity(pos: np.ndarray, mat: np.ndarray, fps: float) -> np.ndarray:
    """Linear velocity (T, 3) in the camera frame by central differences (np.gradient)."""
    v = np.gradient(pos, axis=0) * fps if len(pos) > 1 else np.zeros_like(pos)
    return np.einsum("tji,tj->ti", mat, v)


def velocity_gap(model, layout: JointLayout, dead_reckoned_qpos: np.ndarray,
                 vio_linear_velocity: np.ndarray) -> np.ndarray:
    """(T,) |h_lv_hat - h_lv|^2: the head camera's linear velocity (camera frame) of the
    regressor's dead-reckoned pose against VIO's."""
    pos, mat = head_camera_track(model, layout, dead_reckoned_qpos)
    gap = vio_linear_velocity - camera_velocity(pos, mat, FPS)
    return np.sum(gap * gap, axis=1)


def build_target(bag: str | Path, kinematic: str | Path | None = None) -> RecordingTarget:
    """PoseReg on the recording's flow, each frame placed on its VIO camera pose (as
    kinematic_node does: kinematic/infer.py, take_targets), the markers' object estimates,
    and the velocity gap of lambda_t."""
    from ego_pose_ros.dataset.reader import vio_at_images
    from ego_pose_ros.dynamics.evaluate import marker_tracks
    from ego_pose_ros.humanoid.model import load_model
    from ego_pose_ros.kinematic.evaluate import MeanPoseReference
    from ego_pose_ros.kinematic.flow import flow_sequence
    from ego_pose_ros.kinematic.infer import KinematicEstimator, take_targets
    from ego_pose_ros import recording as rec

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
    dead_reckoned, states, phi = take_targets(estimator, flow_sequence(r.images), start,
                                              vio_pos, vio_quat, anchor="none")
    kin_qpos = place_on_cameras(layout, model, dead_reckoned, vio_pos, vio_quat)
    kin_local, _ = ground_truth_arrays(model, layout, kin_qpos)
    vio_v = r.vio_linear_velocity[idx]
    described = r.info.get("objects", [])
    K = np.asarray(r.camera["K"], float).reshape(3, 3)
    tracks = marker_tracks(described, r.images, K, vio_pos, vio_quat)
    return RecordingTarget(r.info.get("id", Path(bag).name), described, tracks, kin_qpos,
                           states[:, estimator.sl.joint_vel], phi.astype(np.float32),
                           kin_local, vio_pos, vio_quat, vio_v,
                           velocity_gap(model, layout, dead_reckoned, vio_v))


def target_from_reference(model, layout: JointLayout, ref, estimates: dict[str, np.ndarray],
                          vio_linear_velocity: np.ndarray,
                          dead_reckoned_qpos: np.ndarray) -> RecordingTarget:
    """The fine-tuning target of a data set's take from the arrays the benchmark scores it
    on (its TakeReference's sensor-derived parts only: the VIO-placed kinematic targets,
    phi, VIO, the marker estimates), so that the take is tuned on exactly those."""
    kin_local, _ = ground_truth_arrays(model, layout, ref.kin_qpos)
    vio_v = np.asarray(vio_linear_velocity, float)
    return RecordingTarget(ref.take_id, list(ref.objects), dict(estimates), ref.kin_qpos,
                           ref.kin_joint_vel, ref.phi, kin_local, ref.vio_position,
                           ref.vio_quat, vio_v,
                           velocity_gap(model, layout, dead_reckoned_qpos, vio_v))


class FinetuneEnv(gym.Env):
    """The policy's environment on one recording, rewarded against VIO (no ground truth):
    windows of the take run in the loop that scores it (dynamics/loop.py, TakeLoop)."""

    metadata = {"render_modes": []}

    def __init__(self, target: RecordingTarget, layout: JointLayout, pretrained: dict,
                 config: FinetuneConfig):
        self.target, self.layout, self.config = target, layout, config
        self.weights = config.weights()
        self.lam = target.lam(config.lambda_scale)
        self.variant = pretrained["variant"]
        # the runner steps the take exactly as scoring does; its network is the pretrained
        # one (r_a's prior), the actions come from the policy being tuned
        self.runner = pol.PolicyRunner(pretrained, layout)
        self.loop = TakeLoop(self.runner, target, target.tracks)
        self.obs_layout = self.runner.obs_layout
        self.reward_term_names = FT_TERMS + act.get(self.variant).reward_terms \
            + ("head_error_m",)
        D = self.obs_layout.dim
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (D,), np.float32)
        self.action_space = gym.spaces.Box(
            -np.inf, np.inf, (act.action_dim(self.variant, layout.num_joints),), np.float32)
        self._mean: np.ndarray | None = None
        self._prior: np.ndarray | None = None
        self._obs: np.ndarray | None = None
        self._head_prev: np.ndarray | None = None
        self.end = 0

    @property
    def sim(self):
        return self.runner.sim

    @property
    def t(self) -> int:
        return self.loop.t

    def prior_mean(self, obs: np.ndarray) -> np.ndarray:
        """The pretrained policy's mean at raw observations (..., D)."""
        return self.runner.mean(self.runner.norm(np.asarray(obs, float)))

    def observe_policy_mean(self, mean: np.ndarray, prior: np.ndarray | None = None) -> None:
        """The mean of the policy being trained at the current observation (for r_a), and
        the pretrained one's there where the caller has it (a batch computes it at once)."""
        self._mean = np.asarray(mean, float)
        self._prior = prior

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        g = self.target
        start = int((options or {}).get("frame", self.np_random.integers(max(g.num_frames - 1,
                                                                             1))))
        if not 0 <= start < g.num_frames - 1:
            raise ValueError(f"start frame must lie in [0, {g.num_frames - 2}] for take "
                             f"{g.take_id} of {g.num_frames} frames, found {start}")
        self.end = min(start + self.config.horizon, g.num_frames - 1)
        self.loop.start(start)
        self._head_prev = self.sim.data.site_xpos[self.layout.head_camera_site].copy()
        self._obs = self.loop.observation()
        return self._obs, {"frame": start}

    def terms(self, share: np.ndarray | None = None) -> dict[str, float]:
        """The fine-tuning terms of the simulated state against frame t (r_a needs the means
        observed before the step)."""
        L, g, t, d = self.layout, self.target, self.t, self.sim.data
        site = L.head_camera_site
        pos, mat = d.site_xpos[site], d.site_xmat[site].reshape(3, 3)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, d.site_xmat[site])
        vel = mat.T @ ((pos - self._head_prev) * FPS)
        local = local_body_quats(self.sim.model, L, d.xquat)
        out = {
            "r_hp": float(np.exp(-rw.K_HEAD_POSITION * np.sum((g.vio_position[t] - pos) ** 2))),
            "r_hq": float(np.exp(-rw.K_HEAD_ORIENTATION * float(rotation_angle(
                g.vio_quat[t][[1, 2, 3, 0]], quat[[1, 2, 3, 0]])) ** 2)),
            "r_hv": float(np.exp(-rw.K_HEAD_VELOCITY
                                 * np.sum((g.vio_linear_velocity[t] - vel) ** 2))),
            "r_p_kin": float(np.exp(-rw.K_POSE * np.sum(rotation_angle(
                local, g.kin_local_quat[t]) ** 2))),
        }
        if self._mean is None:
            out["r_a"] = 1.0
        else:
            prior = self._prior if self._prior is not None else self.prior_mean(self._prev_obs)
            out["r_a"] = float(np.exp(-rw.K_ACTION * np.sum((self._mean - prior) ** 2)))
        if share is not None:
            out["r_rfc"] = float(act.rfc_term(share))
        out["head_error_m"] = float(np.linalg.norm(pos - g.vio_position[t]))
        return out

    def reward(self, terms: dict[str, float]) -> float:
        w = self.weights
        lam = float(self.lam[self.t]) if self.config.adaptive_lambda else None
        r = sum(w[k] * terms[k] for k in HEAD_TERMS)
        r += w["r_p_kin"] * terms["r_p_kin"] * (lam if lam is not None else 1.0)
        r += w["r_a"] * terms["r_a"] * ((1.0 - lam) if lam is not None else 1.0)
        if "r_rfc" in terms:
            r = (1.0 - act.RFC_WEIGHT) * r + act.RFC_WEIGHT * terms["r_rfc"]
        return float(r)

    def step(self, action, observe: bool = True):
        """gymnasium's step; ``observe`` false leaves the next observation to the caller
        (FinetuneVectorEnv computes a batch's at once)."""
        action = np.asarray(action, float)
        if action.shape != self.action_space.shape or not np.all(np.isfinite(action)):
            raise ValueError(f"expected a finite action of shape {self.action_space.shape}, "
                             f"found shape {action.shape}")
        self._prev_obs = self._obs
        out = self.loop.step(action, recover=False)
        terms = self.terms(act.wrench_share(self.variant, self.layout, action))
        self._mean = self._prior = None
        head = self.sim.data.site_xpos[self.layout.head_camera_site]
        self._head_prev = head.copy()
        lost = terms["head_error_m"] > self.config.max_head_error_m
        fell = out.fell
        unsafe = out.reset and not fell
        terminated = fell or lost or unsafe
        truncated = not terminated and self.t >= self.end
        info = {"reward_terms": terms, "fell": fell, "lost": bool(lost) and not out.reset,
                "failsafe": unsafe, "head_error_m": terms["head_error_m"],
                "lambda": float(self.lam[self.t]), "frame": self.t}
        # a window that ended is not observed again (the vector environment resets it)
        if observe and not terminated:
            self._obs = self.loop.observation()
        return self._obs, self.reward(terms), terminated, truncated, info

    def vectorised(self, num_envs: int) -> "FinetuneVectorEnv":
        return FinetuneVectorEnv(self, num_envs)


class FinetuneVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` windows of one take stepped together (gymnasium's SAME_STEP autoreset,
    as EgoPoseVectorEnv): one policy forward pass and one pass of the pretrained policy (r_a)
    serve them all."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}

    def __init__(self, env: FinetuneEnv, num_envs: int):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, found {num_envs}")
        pretrained = env.runner.payload
        self.envs = [env] + [FinetuneEnv(env.target, env.layout, pretrained, env.config)
                             for _ in range(num_envs - 1)]
        self.num_envs = num_envs
        self.reward_term_names = env.reward_term_names
        self.single_observation_space = env.observation_space
        self.single_action_space = env.action_space
        self.observation_space = gym.vector.utils.batch_space(env.observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(env.action_space, num_envs)

    def observe_policy_mean(self, means: np.ndarray) -> None:
        prior = self.envs[0].prior_mean(np.stack([e._obs for e in self.envs]))
        for e, m, p in zip(self.envs, means, prior):
            e.observe_policy_mean(m, p)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """``seed``: copy i is seeded with seed + i."""
        obs, infos = [], []
        for i, e in enumerate(self.envs):
            o, info = e.reset(seed=None if seed is None else seed + i, options=options)
            obs.append(o)
            infos.append(info)
        return np.stack(obs), {"reset": infos}

    def step(self, actions):
        K, A = self.num_envs, self.single_action_space.shape[0]
        actions = np.asarray(actions, float)
        if actions.shape != (K, A) or not np.all(np.isfinite(actions)):
            raise ValueError(f"expected finite actions of shape {(K, A)}, found "
                             f"shape {actions.shape}")
        steps = [e.step(a, observe=False) for e, a in zip(self.envs, actions)]
        live = [i for i, s in enumerate(steps) if not s[2]]
        if live:
            batch = observe_all([self.envs[i].loop for i in live])
            for i, o in zip(live, batch):
                self.envs[i]._obs = o
        obs = np.stack([e._obs for e in self.envs])
        infos = [s[4] for s in steps]
        info = {"reward_terms": {k: np.array([i["reward_terms"][k] for i in infos])
                                 for k in self.reward_term_names},
                **{k: np.array([i[k] for i in infos])
                   for k in ("fell", "lost", "failsafe", "head_error_m", "lambda", "frame")}}
        return same_step_autoreset(self.envs, obs, np.array([s[1] for s in steps]),
                                   np.array([s[2] for s in steps]),
                                   np.array([s[3] for s in steps]), info)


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
    recording's :func:`build_target` (or a data set take's :func:`target_from_reference`),
    where the caller already has it (the benchmark's ablation tunes one take several
    times)."""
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
        "mean_lambda": float(target.lam(config.lambda_scale).mean())}


LAMBDA_QUANTILES = (0.1, 0.25, 0.5, 0.75, 0.9)


def lambda_distribution(data_dir: str | Path, split: str = "train",
                        kinematic: str | Path | None = None,
                        scales: tuple[float, ...] = (SEED_LAMBDA_SCALE,)) -> dict:
    """The velocity gap of lambda_t over a split's frames, per action and overall: its
    quantiles ((m/s)^2), lambda_t's mean and quantiles at each of ``scales``, and the scale
    at which the median frame has lambda_t = 0.5 (k = ln 2 / median gap): the regressor
    trusted on half the frames. ``ego_pose finetune-lambda``."""
    from ego_pose_ros.dataset.reader import read_take, take_paths
    from ego_pose_ros.dynamics.reference import TakeReference, reference_paths
    from ego_pose_ros.humanoid.model import load_model

    model = load_model()
    layout = JointLayout.from_model(model)
    sel = None if split == "all" else split
    paths = take_paths(data_dir, sel)
    dead = reference_paths(data_dir, sel, kinematic, anchor="none")
    gaps: dict[str, list[np.ndarray]] = {}
    for path, ref_path in zip(paths, dead):
        ref = TakeReference.load(ref_path)
        vio_v = read_take(path, layout, images=False).vio_linear_velocity
        gaps.setdefault(ref.action, []).append(velocity_gap(model, layout, ref.kin_qpos,
                                                            vio_v))
    if not gaps:
        raise ValueError(f"{data_dir}: no takes in split {split!r}")
    groups = {a: np.concatenate(v) for a, v in sorted(gaps.items())}
    groups["overall"] = np.concatenate(list(groups.values()))

    def describe(g: np.ndarray) -> dict:
        row = {"frames": int(g.size),
               "gap_quantiles": dict(zip(map(str, LAMBDA_QUANTILES),
                                         np.quantile(g, LAMBDA_QUANTILES).tolist())),
               "lambda": {str(k): {"mean": float(np.exp(-k * g).mean()),
                                   "quantiles": dict(zip(map(str, LAMBDA_QUANTILES),
                                                         np.quantile(np.exp(-k * g),
                                                                     LAMBDA_QUANTILES).tolist()))}
                          for k in scales}}
        median = float(np.median(g))
        row["median_half_scale"] = float(np.log(2) / median) if median > 0 else None
        return row

    return {"split": split, "takes": len(paths), "scales": list(scales),
            "actions": {a: describe(g) for a, g in groups.items()}}


def format_lambda(result: dict) -> str:
    lines = [f"lambda_t's velocity gap |h_lv_hat - h_lv|^2 ((m/s)^2) over {result['takes']} "
             f"takes of split {result['split']}; lambda_t = exp(-k gap)",
             f"{'action':8s} {'frames':>7s} " + " ".join(f"{'gap p%d' % round(100 * q):>9s}"
                                                      for q in LAMBDA_QUANTILES)
             + " " + " ".join(f"{'mean l k=' + str(k):>12s}" for k in result["scales"])
             + f" {'k(median l=0.5)':>16s}"]
    for action, row in result["actions"].items():
        half = row["median_half_scale"]
        lines.append(f"{action:8s} {row['frames']:7d} " + " ".join(
            f"{v:9.3f}" for v in row["gap_quantiles"].values()) + " " + " ".join(
            f"{row['lambda'][str(k)]['mean']:12.3f}" for k in result["scales"])
            + f" {half if half is None else round(half, 3)!s:>16s}")
    return "\n".join(lines)
