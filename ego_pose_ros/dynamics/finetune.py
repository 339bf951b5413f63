"""`ego_pose finetune`: test-time fine-tuning of the policy on one recording, against its VIO
trajectory (DESIGN.md section 1, stage 3). No ground truth is used.

The camera's VIO pose stands in for the head camera's trajectory. Per control step, against
frame t of the recording:

    r_hp  = exp(-10 |h_p_hat - h_p|^2)            head camera position (m), VIO hat
    r_hq  = exp(-10 |h_q_hat (-) h_q|^2)          head camera orientation (rad)
    r_hv  = exp(-0.1 |h_v_hat - h_v|^2)           head camera linear velocity, camera frame
    r_p'  = exp(-5 sum_j |q_bar_j (-) q_j|^2)     body rotations near the kinematic pose
    r_a   = exp(-1.0 |mu_tilde - a|^2)            the action taken near the pretrained mean
    lambda_t = exp(-k_lambda |h_lv_hat - h_lv|^2) the regressor's own head linear velocity
                                                  (camera frame, its dead-reckoned pose)
                                                  against VIO's
    r = w_hp r_hp + w_hq r_hq + w_hv r_hv + w_p lambda_t r_p' + w_a (1 - lambda_t) r_a

(ours_rfc keeps its force term: (1 - RFC_WEIGHT) r + RFC_WEIGHT r_rfc.) Weights (ours): head
position 0.3, rotation 0.2, velocity 0.1, kinematic 0.2, action 0.2. lambda_t says how far the
regressor's motion agrees with VIO's: where it does, the body should stay near the kinematic
pose; where it does not, near what the pretrained policy would do. r_a is scored on the action
taken (a, not the mean it was drawn about: PPO's gradient reaches a reward only through the
action). The seed's k_lambda = 0.1 makes lambda_t about 1 for any gap under 0.5 m/s;
``lambda_scale`` is measured on the data (``ego_pose finetune-lambda``). The kinematic pose is
VIO-placed every frame, so its own head moves as VIO does: the gap is measured on the
regressor's dead-reckoned pose, the motion the regressor itself predicts.

``terms`` selects a subset for the ablations (the weights of the others are dropped and the
rest renormalised to sum 1) and ``adaptive_lambda: false`` weights r_p' and r_a without
lambda_t. Episodes are windows of the recording run in the loop that scores it
(dynamics/loop.py: the same kinematic targets, start state, objects as they are seen and
fail-safe), from random frames; they end on a fall, the fail-safe, the head camera more than
``max_head_error_m`` from VIO, or at the horizon. Training is PPO (dynamics/ppo.py) from the
pretrained policy's networks and observation statistics, ``envs_per_worker`` windows stepped
together per worker, until the reward stops rising (``plateau_iters``) or ``max_minutes``.

Then the check (``accept``, :func:`vio_check`): the tuned and the starting policy each run the
whole recording deterministically in the scoring loop; the tuned weights are kept only if
their head camera is nearer VIO on average and they are reset no more often. The windows'
reward is a noisy, stochastic-policy measure; the check is the deterministic one a user gets,
still from the sensors alone.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

from ego_pose_ros import checkpoint as ckpt
from ego_pose_ros.atomic import write_text_atomic
from ego_pose_ros.configfile import from_mapping, from_yaml
from ego_pose_ros.dynamics import action as act
from ego_pose_ros.dynamics import policy as pol
from ego_pose_ros.dynamics import reward as rw
from ego_pose_ros.dynamics.config import EnvConfig
from ego_pose_ros.dynamics.env import same_step_autoreset
from ego_pose_ros.dynamics.loop import TakeLoop, observe_all
from ego_pose_ros.dynamics.ppo import PPOConfig, train_ppo
from ego_pose_ros.dynamics.run_state import plain_values
from ego_pose_ros.dynamics.reference import FPS, local_body_quats
from ego_pose_ros.dynamics.reward import FT_TERMS, HEAD_TERMS, MEASURED_LAMBDA_SCALE
from ego_pose_ros.dynamics.targets import RecordingTarget, build_target
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model

# Fine-tuning's optimiser: 2,048 samples an iteration in windows of 2 s, a small policy step
# (the pretrained policy is r_a's prior), at most 3 minutes or until the reward stops rising.
FINETUNE_PPO = PPOConfig(samples_per_iter=2048, iterations=400, max_minutes=3.0, epochs=5,
                         minibatch=512, policy_lr=2e-5, value_lr=3e-4, value_warmup_iters=2,
                         checkpoint_every=20, threads=2, plateau_iters=10, plateau_tol=0.002,
                         env=EnvConfig(horizon=60))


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
    max_head_error_m: float = 0.5
    """The episode ends when the head camera is farther than this from VIO."""
    accept: bool = True
    """Keep the tuned weights only if they pass :func:`vio_check` on the whole recording
    (otherwise the output holds the weights the run started from)."""
    lambda_scale: float = MEASURED_LAMBDA_SCALE
    """k_lambda of lambda_t = exp(-k_lambda |gap|^2), (s/m)^2 (the seed's: 0.1)."""
    head_position_scale: float = rw.K_HEAD_POSITION
    """r_hp's scale, m^-2 (the seed's 10 scores a 10 cm head error 0.90)."""
    head_orientation_scale: float = rw.K_HEAD_ORIENTATION  # r_hq's, rad^-2 (the seed's 10)
    ppo: PPOConfig = field(default_factory=lambda: FINETUNE_PPO)
    """The optimiser's settings (dynamics/ppo.py; a nested mapping ``ppo:`` in a config
    file): ``ppo.env.horizon`` is the episode window, ``ppo.max_minutes`` the budget of one
    run, ``ppo.plateau_iters`` the convergence test. The networks' shape and noise come from
    the pretrained policy (:meth:`training`)."""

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

    def training(self, pretrained: dict) -> PPOConfig:
        """``ppo`` with the pretrained policy's variant, network shape and noise."""
        return dataclasses.replace(
            self.ppo, variant=pretrained["variant"], hidden=tuple(pretrained["hidden"]),
            log_std=float(pretrained["log_std"]),
            wrench_log_std=pretrained.get("config", {}).get("wrench_log_std"),
            obs_clip=float(pretrained.get("obs_clip", 5.0)))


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
        """A training rollout's policy mean here (r_a is then scored on the step's action),
        and the pretrained one's where the caller has it (a batch computes it at once)."""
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
        self.end = min(start + self.config.ppo.env.horizon, g.num_frames - 1)
        self.loop.start(start)
        self._head_prev = self.sim.data.site_xpos[self.layout.head_camera_site].copy()
        self._obs = self.loop.observation()
        return self._obs, {"frame": start}

    def terms(self, share: np.ndarray | None = None,
              action: np.ndarray | None = None) -> dict[str, float]:
        """The fine-tuning terms of the simulated state against frame t (r_a: of ``action``)."""
        L, g, t, d = self.layout, self.target, self.t, self.sim.data
        site = L.head_camera_site
        pos, mat = d.site_xpos[site], d.site_xmat[site].reshape(3, 3)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, d.site_xmat[site])
        vel = mat.T @ ((pos - self._head_prev) * FPS)
        local = local_body_quats(self.sim.model, L, d.xquat)
        prior = None
        if self._mean is not None:
            prior = self._prior if self._prior is not None else self.prior_mean(self._prev_obs)
        out = rw.finetune_terms(pos, quat, vel, local, g.vio_position[t], g.vio_quat[t],
                                g.vio_linear_velocity[t], g.kin_local_quat[t], action, prior,
                                self.config.head_position_scale,
                                self.config.head_orientation_scale)
        if share is not None:
            out["r_rfc"] = float(act.rfc_term(share))
        out["head_error_m"] = float(np.linalg.norm(pos - g.vio_position[t]))
        return out

    def reward(self, terms: dict[str, float]) -> float:
        lam = float(self.lam[self.t]) if self.config.adaptive_lambda else None
        r = rw.finetune_total(terms, self.weights, lam)
        if "r_rfc" in terms:
            r = rw.blend(r, terms["r_rfc"], act.RFC_WEIGHT)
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
        # r_a on the action taken: PPO's gradient reaches a reward only through the action
        terms = self.terms(act.wrench_share(self.variant, self.layout, action), action)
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
    layout = JointLayout.from_model(load_model())
    cfg = from_mapping(FinetuneConfig(), config, "fine-tuning config")
    return FinetuneEnv(RecordingTarget.load(Path(target_path)), layout,
                       pol.load(pretrained_path, layout.joint_names), cfg)


def finetune(bag: str | Path, policy: str | Path | None, out: str | Path,
             config: FinetuneConfig = FinetuneConfig(), kinematic: str | Path | None = None,
             log=print, target: RecordingTarget | None = None,
             start: str | Path | None = None) -> dict:
    """Fine-tune ``policy`` (default: the shipped one) on the recording ``bag``; write
    ``out`` (a policy checkpoint ``ego_pose run --policy`` takes). ``target``: the
    recording's :func:`build_target` (or a data set take's :func:`target_from_reference`),
    where the caller already has it (the benchmark's ablation tunes one take several
    times). ``start``: a fine-tuned checkpoint of ``policy`` to go on from (online
    adaptation's previous round); r_a's prior stays ``policy``."""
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
        cfg_dict = plain_values(asdict(config))
        make_env = functools.partial(finetune_env, str(target_path), str(policy), cfg_dict)
        start_from = pol.load(start) if start else pretrained
        summary = train_ppo(make_env, out, config.training(pretrained), pretrained["env_config"],
                            log=log, start_from=start_from,
                            meta={"finetuned_on": str(bag), "finetune": cfg_dict,
                                  "pretrained": str(policy)})
        check = accept_or_revert(out, start_from, target) if config.accept else None
    return {k: v for k, v in summary.items() if k != "history"} | {
        "take": target.take_id, "frames": target.num_frames,
        "mean_lambda": float(target.lam(config.lambda_scale).mean()), "vio_check": check}


def vio_run(payload: dict, target: RecordingTarget, layout: JointLayout) -> dict:
    """A policy run deterministically over the whole recording in the loop that scores it
    (resets and all): its head camera's mean distance from VIO (m) and its resets (falls
    and fail-safe). Sensors only: no ground truth."""
    runner = pol.PolicyRunner(payload, layout)
    loop = TakeLoop(runner, target, target.tracks)
    runner.reset_counts()
    loop.start(0)
    site, errors = layout.head_camera_site, []
    for t in range(target.num_frames):
        if t:
            loop.step()
        errors.append(np.linalg.norm(runner.sim.data.site_xpos[site] - target.vio_position[t]))
    return {"head_error_m": round(float(np.mean(errors)), 5),
            "resets": runner.fall_resets + runner.failsafe_resets}


def vio_check(before: dict, after: dict) -> bool:
    """Whether the tuned policy's run (``after``, :func:`vio_run`) beats the one it started
    from: its head camera nearer VIO on average, and reset no more often. On the ablation
    takes of the best variant a fine-tuning that raised E_root moved the head away from VIO
    or added resets (docs/ablation), while the reward of the tuning windows did not show it."""
    return after["head_error_m"] < before["head_error_m"] and after["resets"] <= before["resets"]


def accept_or_revert(out: str | Path, before: dict, target: RecordingTarget) -> dict:
    """Check the fine-tuned checkpoint ``out`` against the payload it started from
    (``before``) on ``target`` (:func:`vio_check`); if it fails, ``out`` gets ``before``'s
    networks and observation statistics (its run's log stays). The outcome goes into the
    checkpoint and its ``.train.json`` (``vio_check``) and is returned. Idempotent: a
    checkpoint already checked is left as it is."""
    out = Path(out)
    payload = pol.load(out)
    if "vio_check" in payload:
        return json.loads(payload["vio_check"])
    layout = JointLayout.from_model(load_model())
    check = {"before": vio_run(before, target, layout), "after": vio_run(payload, target, layout)}
    check["accepted"] = vio_check(check["before"], check["after"])
    if not check["accepted"]:
        payload.update({k: before[k] for k in ("policy", "value", "obs_mean", "obs_var",
                                                 "obs_count") if k in before})
    payload["vio_check"] = json.dumps(check)
    ckpt.save(out, payload)
    log = Path(str(out.with_suffix("")) + ".train.json")
    if log.is_file():
        write_text_atomic(log, json.dumps(json.loads(log.read_text()) | {"vio_check": check},
                                          indent=1))
    return check
