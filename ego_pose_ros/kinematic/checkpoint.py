"""The regressor's checkpoint: everything inference needs, in one file (written and read by
ego_pose_ros/checkpoint.py): weights, the flow scale and state normalisation, the network
config, the joint layout it was trained for, the training config and curves."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from ego_pose_ros.checkpoint import CheckpointError, load_checked
from ego_pose_ros.kinematic.model import NetConfig, PoseRegNet

FORMAT = "ego_pose_ros/kinematic"
VERSION = 1
REQUIRED = ("format", "version", "net", "state_dict", "flow_scale", "z_mean", "z_std",
            "joint_names", "fps")


def load(path: str | Path, joint_names: tuple[str, ...] | None = None) -> dict:
    """Load and check a checkpoint; ``joint_names`` is the humanoid it must match."""
    return load_checked(path, FORMAT, VERSION, REQUIRED, joint_names)


def net_config(payload: dict) -> NetConfig:
    raw = dict(payload["net"])
    for key in ("flow_shape", "channels", "mlp"):
        raw[key] = tuple(raw[key])
    return NetConfig(**raw)


def build_net(payload: dict) -> PoseRegNet:
    net = PoseRegNet(net_config(payload))
    try:
        net.load_state_dict(payload["state_dict"])
    except RuntimeError as exc:
        raise CheckpointError(f"checkpoint weights do not fit its network config: {exc}") \
            from exc
    net.eval()
    return net


def net_dict(cfg: NetConfig) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(cfg).items()}
