"""The training environment of the physics policy, with gymnasium's Env API.

One episode is a window of one take. Reset: a take drawn at random (or given), a start frame
drawn at random (reference state initialisation), the humanoid at the true pose and velocity
of that frame, the box where it truly is. Step t -> t+1: the action a_t becomes the PD target
of every non-root hinge for frame t+1 (ours: q_d = q_bar_{t+1} + a_t, a residual on the
kinematic pose; the EgoPose baseline: q_d = a_t), clipped to the joint ranges, and the scene is
simulated for one control step (5 x 1/150 s by default, EnvConfig). The reward compares the simulated humanoid with
the ground truth of frame t+1 (reward.py); ``info["reward_terms"]`` holds the five terms.

Termination: a fall (head under 0.6 m or pelvis under 0.3 m, dynamics/tracking.py), the
fail-safe (dynamics/failsafe.py: root tilt against the VIO-placed kinematic pose, head camera
against VIO; the rule that resets a test take), or a tracking failure: the root farther than
``max_root_error_m`` from the true root. Truncation:
the window's horizon, or the take's last frame.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from ego_pose_ros.dynamics import action as act
from ego_pose_ros.dynamics import reward as rw
from ego_pose_ros.dynamics.action import target_angles
from ego_pose_ros.dynamics.config import EnvConfig
from ego_pose_ros.dynamics.observation import (ObjectBatch, ObservationLayout, observations,
                                               vio_camera)
from ego_pose_ros.dynamics.reference import FPS, TakeReference, local_body_quats, root_relative
from ego_pose_ros.dynamics.sim import SceneSim
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.humanoid.placement import anchored, kinematic_state, root_yaw
from ego_pose_ros.scene.objects import SceneObject

MAX_SCENE_STATES = 8  # per environment; each is 0.6 MB, and another costs 1 ms to make


# One control step of one or more EgoPoseEnv at once: the single environment is the batch of
# one, EgoPoseVectorEnv the batch of its copies, so that both run the same code.

def _state(envs: list["EgoPoseEnv"]):
    """qpos (N, nq), qvel (N, nv), and the world positions (N, nb, 3) and quaternions
    (N, nb, 4) of the bodies up to the humanoid's last (they come before the objects')."""
    L = envs[0].layout
    nb = int(np.max(L.body_ids)) + 1
    qpos, qvel = np.empty((len(envs), L.nq)), np.empty((len(envs), L.nv))
    xpos, xquat = np.empty((len(envs), nb, 3)), np.empty((len(envs), nb, 4))
    for i, e in enumerate(envs):
        d = e.sim.data
        qpos[i], qvel[i] = d.qpos[:L.nq], d.qvel[:L.nv]
        xpos[i], xquat[i] = d.xpos[:nb], d.xquat[:nb]
    return qpos, qvel, xpos, xquat


def _observations(envs: list["EgoPoseEnv"], qpos, qvel, xpos) -> np.ndarray:
    """s_t of each environment, (N, dim): its simulated state and its take's frame t + 1."""
    e0 = envs[0]
    nxt = [min(e.t + 1, e.ref.num_frames - 1) for e in envs]
    kin = np.stack([e.ref.kin_qpos[n] for e, n in zip(envs, nxt)])
    kin_prev = np.stack([e.ref.kin_qpos[n - 1] for e, n in zip(envs, nxt)])
    kin_vel = np.stack([e.ref.kin_joint_vel[n] for e, n in zip(envs, nxt)])
    phi = np.stack([e.ref.phi[n] for e, n in zip(envs, nxt)])
    objects = ObjectBatch.from_lists([e.sim.object_states() for e in envs])
    head = vio = None
    if e0.obs_layout.vio_dim:
        head = np.stack([e.sim.head_camera_state() for e in envs])
        vio = vio_camera(np.stack([e.ref.vio_position[n] for e, n in zip(envs, nxt)]),
                         np.stack([e.ref.vio_quat[n] for e, n in zip(envs, nxt)]),
                         np.stack([e.ref.vio_position[max(n - 1, 0)] for e, n in zip(envs, nxt)]),
                         FPS)
    return observations(e0.obs_layout, e0.layout, qpos, qvel, xpos[:, e0.layout.body_ids], phi,
                        objects, kin, kin_prev, kin_vel, FPS, head, vio)


def _terms(envs: list["EgoPoseEnv"], qpos, qvel, xpos, xquat) -> dict[str, np.ndarray]:
    """The reward terms (each (N,)) of each simulated state against its frame t."""
    L = envs[0].layout
    refs = [(e.ref, e.t) for e in envs]
    gt_q = np.stack([r.gt_qpos[t] for r, t in refs])
    gt_v = np.stack([r.gt_qvel[t] for r, t in refs])
    local = local_body_quats(envs[0].sim.model, L, xquat)
    root_pos, root_quat = L.root_pos(qpos), L.root_quat(qpos)
    ee = root_relative(xpos[:, L.end_effector_ids], root_pos, root_quat)
    return rw.reward_term_arrays(
        local, np.stack([r.gt_local_quat[t] for r, t in refs]), ee,
        np.stack([r.gt_ee[t] for r, t in refs]), L.root_linvel(qvel), L.root_linvel(gt_v),
        L.root_angvel(qvel), L.root_angvel(gt_v), root_quat, L.root_quat(gt_q), root_pos,
        L.root_pos(gt_q), envs[0].config.root_position_scale,
        envs[0].config.root_orientation_scale)


def _advance(envs: list["EgoPoseEnv"], actions: np.ndarray):
    """Step every environment with its row of ``actions`` (N, J); (observations, rewards,
    terminated, truncated, info), each with one row per environment, no reset."""
    if any(e.ref is None for e in envs):
        raise RuntimeError("call reset() before step()")
    L, cfg = envs[0].layout, envs[0].config
    kin = np.stack([e.ref.kin_qpos[e.t + 1] for e in envs])
    variant = envs[0].variant
    targets = target_angles(variant, L, actions, kin, cfg.action_ref)
    share = act.wrench_share(variant, L, actions)
    wrench = None if share is None else act.root_wrench(
        share, np.stack([L.root_quat(e.sim.data.qpos) for e in envs]))
    fell = np.empty(len(envs), bool)
    before = np.stack([e.sim.data.qvel[L.joint_qvel] for e in envs]) if cfg.smooth_weight \
        else None
    for i, e in enumerate(envs):
        fell[i] = e.sim.step(targets[i], None, None if wrench is None else wrench[i])
        e.t += 1
    qpos, qvel, xpos, xquat = _state(envs)
    terms = _terms(envs, qpos, qvel, xpos, xquat)
    d = L.root_pos(qpos) - np.stack([L.root_pos(e.ref.gt_qpos[e.t]) for e in envs])
    root_error = np.sqrt((d * d).sum(axis=-1))
    lost = root_error > cfg.max_root_error_m
    head = np.stack([e.sim.data.site_xpos[L.head_camera_site] for e in envs])
    failsafe = cfg.failsafe.triggered(
        L.root_quat(qpos), np.stack([L.root_quat(e.ref.kin_qpos[e.t]) for e in envs]), head,
        np.stack([e.ref.vio_position[e.t] for e in envs])) & ~fell
    terminated = fell | lost | failsafe
    truncated = ~terminated & np.array([e.t >= e.end for e in envs])
    reward = rw.total(terms, cfg.weights)
    if before is not None:
        terms["r_acc"] = rw.smoothness_term((qvel[:, L.joint_qvel] - before) * FPS,
                                            cfg.smooth_scale)
        reward = rw.blend(reward, terms["r_acc"], cfg.smooth_weight)
    if share is not None:
        terms["r_rfc"] = act.rfc_term(share)
        reward = rw.blend(reward, terms["r_rfc"], act.RFC_WEIGHT)
    info = {"reward_terms": terms, "fell": fell, "lost": lost, "failsafe": failsafe,
            "root_error_m": root_error, "frame": np.array([e.t for e in envs])}
    if wrench is not None:
        info["force_N"] = np.linalg.norm(wrench[:, :3], axis=1)
        info["torque_Nm"] = np.linalg.norm(wrench[:, 3:], axis=1)
    return (_observations(envs, qpos, qvel, xpos), reward, terminated, truncated, info)


class EgoPoseEnv(gym.Env):
    metadata = {"render_modes": []}
    reward_term_names = rw.TERMS

    def __init__(self, references: list[TakeReference], layout: JointLayout,
                 variant: str = "ours", config: EnvConfig | None = None,
                 scenes: dict[int, SceneSim] | None = None):
        """``scenes``: take index -> a simulation of its scene, shared by environments over
        the same references (EgoPoseVectorEnv), whose models they share."""
        if not references:
            raise ValueError("the environment needs at least one take reference")
        self.references = references
        self.layout = layout
        self.config = config or EnvConfig()
        self.obs_layout = ObservationLayout(variant, layout.num_joints, len(layout.body_ids),
                                            references[0].phi.shape[1],
                                            self.config.root_target, self.config.vio_head)
        self.variant = variant
        self.reward_term_names = (rw.TERMS + (("r_acc",) if self.config.smooth_weight else ())
                                  + act.get(variant).reward_terms)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self.obs_layout.dim,),
                                                np.float32)
        self.action_space = gym.spaces.Box(-np.inf, np.inf,
                                           (act.action_dim(variant, layout.num_joints),),
                                           np.float32)
        self._scenes = {} if scenes is None else scenes
        self._sims: dict[int, SceneSim] = {}  # this environment's own states, latest last
        self.ref: TakeReference | None = None
        self.sim: SceneSim | None = None
        self._humanoid = None  # the humanoid alone, to place stalled targets on VIO
        self.t = self.end = 0

    @property
    def dt(self) -> float:
        return 1.0 / FPS

    def _sim(self, i: int) -> SceneSim:
        if i in self._sims:
            self._sims[i] = self._sims.pop(i)
        else:
            objects = [SceneObject.from_description(d) for d in self.references[i].objects]
            sim = SceneSim.for_config(objects, self.layout, self.config,
                                      model_from=self._scenes.get(i))
            self._scenes.setdefault(i, sim)
            self._sims[i] = sim
            while len(self._sims) > MAX_SCENE_STATES:
                del self._sims[next(iter(self._sims))]
        return self._sims[i]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        i = int(options.get("take", self.np_random.integers(len(self.references))))
        self.ref = self.references[i]
        T = self.ref.num_frames
        if "frame" in options:
            start = int(options["frame"])
        elif self.config.start_frames:
            start = int(self.np_random.choice(self.config.start_frames))
        else:
            start = int(self.np_random.integers(max(T - 1, 1)))
        if not 0 <= start < T - 1:
            raise ValueError(f"start frame must lie in [0, {T - 2}] for take "
                             f"{self.ref.take_id} of {T} frames, found {start}")
        self.t, self.end = start, min(start + self.config.horizon, T - 1)
        if (self.config.stale_target_fraction
                and self.np_random.random() < self.config.stale_target_fraction):
            self.ref = self._stale(self.ref, start)
        self.sim = self._sim(i)
        poses = {n: (p[start], self.ref.object_quat[n][start])
                 for n, p in self.ref.object_position.items()}
        init = options.get("init")
        if init is None:
            kin = self.np_random.random() < self.config.kinematic_init_fraction
            init = "kinematic" if kin else "ground_truth"
        if init == "kinematic":
            ref = self.ref
            q, v = kinematic_state(self.layout, ref.kin_qpos[start],
                                   ref.kin_qpos[start - 1] if start else None,
                                   ref.kin_joint_vel[start], FPS)
            g = ref.gt_qpos[start]
            q, v = anchored(self.layout, q, v, self.layout.root_pos(g),
                            root_yaw(self.layout, g))
        elif init == "ground_truth":
            q, v = self.ref.gt_qpos[start], self.ref.gt_qvel[start]
        else:
            raise ValueError(f"init must be 'ground_truth' or 'kinematic', found {init!r}")
        self.sim.reset(q, v, poses)
        return self._observation(), {"take": self.ref.take_id, "frame": start, "init": init}

    def _stale(self, ref: TakeReference, start: int) -> TakeReference:
        """``ref`` with its targets stalled over a window drawn inside this episode
        (EnvConfig.stale_target_fraction): a length in ``stale_target_s``, a first frame
        anywhere from the start to the window's end, cut at the episode's end."""
        if self._humanoid is None:
            self._humanoid = load_model()
        shortest, longest = self.config.stale_target_s
        n = max(int(round(self.np_random.uniform(shortest, longest) * FPS)), 1)
        first = int(self.np_random.integers(start, self.end + 1))
        return ref.with_stale_targets(self.layout, self._humanoid, first,
                                      min(first + n - 1, self.end))

    def _observation(self) -> np.ndarray:
        qpos, qvel, xpos, _ = _state([self])
        return _observations([self], qpos, qvel, xpos)[0]

    def terms(self) -> dict[str, float]:
        """The reward terms of the simulated state against the ground truth of frame t."""
        return {k: float(v[0]) for k, v in _terms([self], *_state([self])).items()}

    def step(self, action):
        action = np.asarray(action, float)
        if action.shape != self.action_space.shape or not np.all(np.isfinite(action)):
            raise ValueError(f"expected a finite action of shape {self.action_space.shape}, "
                             f"found shape {action.shape}")
        obs, reward, terminated, truncated, info = _advance([self], action[None])
        info = {"reward_terms": {k: float(v[0]) for k, v in info["reward_terms"].items()},
                "fell": bool(info["fell"][0]), "lost": bool(info["lost"][0]),
                "failsafe": bool(info["failsafe"][0]),
                "root_error_m": float(info["root_error_m"][0]), "frame": self.t,
                **{k: float(info[k][0]) for k in ("force_N", "torque_Nm") if k in info}}
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), info


class EgoPoseVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` copies of one :class:`EgoPoseEnv` (sharing its take references), stepped
    together: each copy simulates its own scene, and the observations and rewards of all of
    them are computed in one pass of numpy over the batch, which is where most of a step's
    Python time went (cProfile: observation and reward were 85% of the step outside
    MuJoCo). An episode that ends is reset in the same step (gymnasium's SAME_STEP
    autoreset): the returned row is the new episode's first observation, and, as gymnasium's
    own vector environments do, ``info["final_obs"]`` and ``info["final_info"]`` hold the last
    observation and the step's info of the episode that ended (masks ``_final_obs`` and
    ``_final_info``)."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}

    def __init__(self, env: EgoPoseEnv, num_envs: int):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, found {num_envs}")
        self.envs = [env] + [EgoPoseEnv(env.references, env.layout, env.variant, env.config,
                                        scenes=env._scenes) for _ in range(num_envs - 1)]
        self.num_envs = num_envs
        self.layout, self.obs_layout, self.config = env.layout, env.obs_layout, env.config
        self.reward_term_names = env.reward_term_names
        self.single_observation_space = env.observation_space
        self.single_action_space = env.action_space
        self.observation_space = gym.vector.utils.batch_space(env.observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(env.action_space, num_envs)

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
        obs, rewards, terminated, truncated, info = _advance(self.envs, actions)
        return same_step_autoreset(self.envs, obs, rewards, terminated, truncated, info)


def same_step_autoreset(envs: list[gym.Env], obs: np.ndarray, rewards, terminated, truncated,
                        info: dict):
    """gymnasium's SAME_STEP autoreset of a batch step: every environment whose episode
    ended is reset, its row of ``obs`` becomes the new episode's first observation, and
    ``info["final_obs"]`` / ``info["final_info"]`` (masks ``_final_obs``, ``_final_info``)
    keep the ended episodes' last observation and the step's info."""
    done = terminated | truncated
    if done.any():
        info["final_info"], info["_final_info"] = dict(info), done
        info["final_obs"] = np.full(len(envs), None, object)  # one per ended episode
        info["_final_obs"] = done
        for i in np.flatnonzero(done):
            info["final_obs"][i] = obs[i].copy()
            obs[i], _ = envs[i].reset()
    return obs, rewards, terminated, truncated, info
