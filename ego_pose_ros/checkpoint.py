"""Checkpoints of the regressor (kinematic/checkpoint.py) and of the policies
(dynamics/policy.py): written atomically, read with ``torch.load(weights_only=True)`` and
checked for their format, version, keys and humanoid before anything uses them."""

from __future__ import annotations

from pathlib import Path

import torch

from ego_pose_ros.atomic import replacing


class CheckpointError(ValueError):
    """A checkpoint that is not what the code asked for: unreadable, of another format or
    version, lacking a key, or made for another humanoid."""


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
