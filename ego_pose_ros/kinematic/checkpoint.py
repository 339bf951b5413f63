"""The regressor's checkpoint: everything inference needs, in one file, loaded with
``torch.load(weights_only=True)``: weights, the flow scale and state normalisation, the
network config, the joint layout it was trained for, the training config and curves."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import torch

from ego_pose_ros.atomic import replacing
from ego_pose_ros.kinematic.model import NetConfig, PoseRegNet

FORMAT = "ego_pose_ros/kinematic"
VERSION = 1
REQUIRED = ("format", "version", "net", "state_dict", "flow_scale", "z_mean", "z_std",
            "joint_names", "fps")


class CheckpointError(ValueError):
    """A checkpoint that is not a kinematic regressor of this layout."""


def save(path: str | Path, payload: dict) -> None:
    """Write atomically (temporary file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with replacing(path) as tmp:
        torch.save(payload, tmp)


def load_checked(path: str | Path, fmt: str, version: int, required: tuple[str, ...],
                 joint_names: tuple[str, ...] | None, what: str = "checkpoint") -> dict:
    """Load a checkpoint with ``torch.load(weights_only=True)`` and check its format, version,
    keys and (``joint_names``) the humanoid it was made for; CheckpointError otherwise."""
    path = Path(path)
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no such {what}") from None
    except Exception as exc:  # a torch unpickling error names no path
        raise CheckpointError(f"{path}: not a readable torch checkpoint: {exc}") from exc
    if not isinstance(payload, dict) or payload.get("format") != fmt:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise CheckpointError(f"{path}: expected a {fmt} checkpoint, found {found!r}")
    missing = [k for k in required if k not in payload]
    if missing:
        raise CheckpointError(f"{path}: {what} lacks {missing}")
    if payload["version"] != version:
        raise CheckpointError(f"{path}: {what} version {payload['version']}, this code "
                              f"reads version {version}")
    if joint_names is not None and tuple(payload["joint_names"]) != tuple(joint_names):
        raise CheckpointError(
            f"{path}: trained for a humanoid with {len(payload['joint_names'])} joints "
            f"({payload['joint_names'][:3]}...), this one has {len(joint_names)} "
            f"({list(joint_names[:3])}...): wrong joint layout")
    return payload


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
