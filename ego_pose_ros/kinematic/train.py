"""`ego_pose train-kinematic`: train PoseReg on a generated data set's training split.

Windows of WINDOW frames from random training takes (the LSTM starts each window from a
zero state, as it does at frame 0 of a take), MSE between predicted and true kinematic
states, both normalised by the training split's per-dimension mean and std. The checkpoint
is written every ``checkpoint_every`` steps and at the end (atomically), and ``--resume``
continues from it within the same total budget.
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from ego_pose_ros.atomic import replacing
from ego_pose_ros.checkpoint import save
from ego_pose_ros.configfile import from_yaml
from ego_pose_ros.dataset.reader import check_split_key, load_manifest, read_take, take_paths
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.kinematic import checkpoint as ckpt
from ego_pose_ros.kinematic.flow import cached_flow
from ego_pose_ros.kinematic.model import NetConfig, PoseRegNet
from ego_pose_ros.kinematic.state import StateLayout, qpos_to_state


@dataclass(frozen=True)
class TrainConfig:
    seed: int = 0
    """Seeds torch and the window sampler."""
    window: int = 90
    """Frames per training window (3 s)."""
    batch: int = 16
    """Windows per step."""
    lr: float = 1e-3
    """Adam learning rate at the start; cosine decay to lr_final over max_steps."""
    lr_final: float = 5e-5
    """Learning rate at max_steps."""
    max_steps: int = 20000
    """Upper bound on optimiser steps."""
    max_minutes: float = 40.0
    """Wall-clock budget in minutes, over all resumed runs together."""
    grad_clip: float = 1.0
    """Gradient norm clip."""
    eval_every: int = 250
    """Steps between test-split losses (for the curves)."""
    checkpoint_every: int = 500
    """Steps between checkpoints."""
    threads: int = 2
    """torch CPU threads."""
    split_key: str = "split"
    """The manifest's split that defines train and test: ``split`` (takes drawn at random,
    every subject in both) or ``cross_subject_split`` (the held-out subjects are test)."""

    def __post_init__(self):
        check_split_key(self.split_key)

    @classmethod
    def from_yaml(cls, path: str | Path) -> "TrainConfig":
        return from_yaml(cls, path)


@dataclass
class Split:
    flows: list[np.ndarray]  # per take (T, 2, h, w)
    states: list[np.ndarray]  # per take (T, D)
    qpos: list[np.ndarray]
    actions: list[str]
    ids: list[str]


def load_split(data_dir: Path, layout: JointLayout, split: str, fps: float = 30.0,
               split_key: str = "split") -> Split:
    cache = data_dir / "cache" / "flow"
    out = Split([], [], [], [], [])
    for path in take_paths(data_dir, split, split_key):
        take = read_take(path, layout, images=False)
        flow = cached_flow(path, cache)
        if len(flow) != take.num_frames:
            raise ValueError(f"{path}: {len(flow)} flow frames for {take.num_frames} images")
        out.flows.append(flow)
        out.states.append(qpos_to_state(layout, take.qpos, fps))
        out.qpos.append(take.qpos)
        out.actions.append(take.action)
        out.ids.append(take.take_id)
    if not out.ids:
        raise ValueError(f"{data_dir}: no {split} takes in the manifest ({split_key})")
    return out


def normalisation(train: Split) -> tuple[float, np.ndarray, np.ndarray]:
    flows = np.concatenate(train.flows)
    states = np.concatenate(train.states)
    std = states.std(axis=0)
    return float(flows.std() + 1e-6), states.mean(axis=0), np.maximum(std, 1e-3)


def _windows(split: Split, rng, window: int, batch: int):
    flows, states = [], []
    for _ in range(batch):
        k = int(rng.integers(len(split.ids)))
        T = len(split.states[k])
        start = int(rng.integers(0, max(1, T - window + 1)))
        flows.append(split.flows[k][start:start + window])
        states.append(split.states[k][start:start + window])
    n = min(len(f) for f in flows)
    return np.stack([f[:n] for f in flows]), np.stack([s[:n] for s in states])


def _plot(curves: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    steps, loss = np.array(curves["train_step"]), np.array(curves["train_loss"])
    if len(loss) > 20:
        k = 20
        loss = np.convolve(loss, np.ones(k) / k, mode="valid")
        steps = steps[k - 1:]
    ax.plot(steps, loss, label="train (20-step mean)")
    ax.plot(curves["test_step"], curves["test_loss"], "o-", label="test split")
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("normalised MSE")
    ax.legend()
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def test_loss(net, split: Split, flow_scale, z_mean, z_std) -> float:
    net.eval()
    losses = []
    with torch.no_grad():
        for f, s in zip(split.flows, split.states):
            z, _, _ = net(torch.from_numpy(f[None] / flow_scale).float())
            target = torch.from_numpy(((s - z_mean) / z_std)[None]).float()
            losses.append(float(((z - target) ** 2).mean()))
    net.train()
    return float(np.mean(losses))


def _lr_at(config: TrainConfig, step: int) -> float:
    """The cosine schedule from ``lr`` to ``lr_final`` over ``max_steps``."""
    frac = min(1.0, step / max(1, config.max_steps))
    return config.lr_final + 0.5 * (config.lr - config.lr_final) * (1 + np.cos(np.pi * frac))


def _train_step(net, opt, split, rng, config: TrainConfig, step: int,
                norm: tuple) -> tuple[float, int]:
    """One optimiser step on a batch of random windows; its loss and frame count."""
    flow_scale, z_mean, z_std = norm
    f, s = _windows(split, rng, config.window, config.batch)
    flow = torch.from_numpy(f / flow_scale).float()
    target = torch.from_numpy((s - z_mean) / z_std).float()
    for group in opt.param_groups:
        group["lr"] = float(_lr_at(config, step))
    z, _, _ = net(flow)
    loss = ((z - target) ** 2).mean()
    opt.zero_grad()
    loss.backward()
    torch.nn.utils.clip_grad_norm_(net.parameters(), config.grad_clip)
    opt.step()
    return float(loss.detach()), f.shape[0] * f.shape[1]


def _payload(net_cfg: NetConfig, net, opt, norm: tuple, layout: JointLayout,
             config: TrainConfig, step: int, elapsed: float, curves: dict, data: dict) -> dict:
    """The checkpoint: what inference needs (kinematic/checkpoint.py) and what resuming
    needs (the optimiser, step, wall time, curves), with the data it was trained on."""
    flow_scale, z_mean, z_std = norm
    return {
        "format": ckpt.FORMAT, "version": ckpt.VERSION, "net": ckpt.net_dict(net_cfg),
        "state_dict": net.state_dict(), "optimizer": opt.state_dict(),
        "flow_scale": flow_scale, "z_mean": torch.tensor(z_mean),
        "z_std": torch.tensor(z_std), "joint_names": list(layout.joint_names),
        "fps": 30.0, "train_config": asdict(config), "step": step, "elapsed_s": elapsed,
        "curves": curves, "data": data,
        "versions": {"torch": str(torch.__version__), "python": platform.python_version()},
    }


def _resume(out: Path, layout: JointLayout, key: str, net, opt) -> tuple:
    """The checkpoint at ``out`` into ``net`` and ``opt``: its step, wall time, curves and
    normalisation; ValueError for a checkpoint of another split."""
    payload = ckpt.load(out, layout.joint_names)
    was = payload.get("train_config", {}).get("split_key", "split")
    if was != key:
        raise ValueError(f"{out} was trained on the {was!r} split; cannot resume it on "
                         f"{key!r}")
    net.load_state_dict(payload["state_dict"])
    opt.load_state_dict(payload["optimizer"])
    norm = (payload["flow_scale"], payload["z_mean"].numpy(), payload["z_std"].numpy())
    return payload["step"], payload["elapsed_s"], payload["curves"], norm


def train(data_dir: str | Path, out: str | Path, config: TrainConfig = TrainConfig(),
          resume: bool = False, progress: bool = True, net_cfg: NetConfig | None = None) -> dict:
    """Train PoseReg on the data set's training split (``resume``: from the checkpoint at
    ``out``, within the same budget); writes the checkpoint, its curves and a summary."""
    data_dir, out = Path(data_dir), Path(out)
    torch.set_num_threads(config.threads)
    layout = JointLayout.from_model(load_model())
    manifest = load_manifest(data_dir)
    key = config.split_key
    train_split = load_split(data_dir, layout, "train", split_key=key)
    held_out = bool(take_paths(data_dir, "test", key))
    # a data set too small to have test takes: the curve then shows the training takes
    test_split = load_split(data_dir, layout, "test", split_key=key) if held_out \
        else train_split
    flow_scale, z_mean, z_std = normalisation(train_split)
    sl = StateLayout(layout.num_joints)
    shape = tuple(train_split.flows[0].shape[1:])
    net_cfg = net_cfg or NetConfig(flow_shape=shape, state_dim=sl.dim)
    torch.manual_seed(config.seed)
    net = PoseRegNet(net_cfg)
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    step, elapsed = 0, 0.0
    curves = {"train_step": [], "train_loss": [], "test_step": [], "test_loss": []}
    rng = np.random.default_rng(config.seed)
    if resume and out.exists():
        step, elapsed, curves, (flow_scale, z_mean, z_std) = _resume(out, layout, key, net, opt)
        rng = np.random.default_rng([config.seed, step])
    budget = config.max_minutes * 60.0

    data = {"dir": str(data_dir), "parameters_seed": manifest["parameters"]["seed"],
            "takes": manifest["parameters"]["takes"], "split_key": key,
            "train_takes": len(train_split.ids),
            "test_takes": len(test_split.ids) if held_out else 0,
            "train_frames": int(sum(len(s) for s in train_split.states))}

    def payload_now() -> dict:
        return _payload(net_cfg, net, opt, (flow_scale, z_mean, z_std), layout, config, step,
                        elapsed, curves, data)

    bar = tqdm(total=config.max_steps, initial=step, unit="step", disable=not progress)
    start = time.perf_counter() - elapsed
    samples = 0
    t_run = time.perf_counter()
    while step < config.max_steps and time.perf_counter() - start < budget:
        loss, frames = _train_step(net, opt, train_split, rng, config, step,
                                   (flow_scale, z_mean, z_std))
        step += 1
        samples += frames
        curves["train_step"].append(step)
        curves["train_loss"].append(loss)
        if step % config.eval_every == 0 or step == 1:
            curves["test_step"].append(step)
            curves["test_loss"].append(test_loss(net, test_split, flow_scale, z_mean, z_std))
            bar.set_postfix(train=f"{loss:.3f}", test=f"{curves['test_loss'][-1]:.3f}")
        if step % config.checkpoint_every == 0:
            elapsed = time.perf_counter() - start
            save(out, payload_now())
        bar.update(1)
    bar.close()
    elapsed = time.perf_counter() - start
    if not curves["test_step"] or curves["test_step"][-1] != step:
        curves["test_step"].append(step)
        curves["test_loss"].append(test_loss(net, test_split, flow_scale, z_mean, z_std))
    payload = payload_now()
    run_s = time.perf_counter() - t_run
    payload["last_run"] = {"seconds": run_s, "frames_per_s": samples / max(run_s, 1e-9)}
    save(out, payload)
    _plot(curves, out.with_suffix(".curves.png"))
    summary = {"steps": step, "elapsed_s": round(elapsed, 1),
               "train_loss": float(np.mean(curves["train_loss"][-50:])),
               "test_loss": curves["test_loss"][-1],
               "frames_per_s": round(samples / max(run_s, 1e-9), 1)}
    (out.with_suffix(".train.json")).write_text(json.dumps(summary, indent=1) + "\n")
    return summary
