"""Frozen dataclass configs read from YAML, with every key and type checked."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path


def from_yaml(cls, path: str | Path):
    """An instance of the dataclass ``cls`` from a YAML mapping of some of its fields."""
    import yaml

    raw = yaml.safe_load(Path(path).read_text()) or {}
    if not isinstance(raw, dict):
        raise ValueError(f"{path}: expected a mapping of settings, found {type(raw).__name__}")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ValueError(f"{path}: unknown keys {unknown}; expected some of {sorted(known)}")
    out = {}
    defaults = cls()
    for key, value in raw.items():
        default = getattr(defaults, key)
        if default is None:  # an optional setting: None or a number
            if value is not None and (isinstance(value, bool)
                                      or not isinstance(value, (int, float))):
                raise ValueError(f"{path}: {key} must be a number or null, found {value!r}")
            out[key] = None if value is None else float(value)
            continue
        if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(default, tuple) and isinstance(value, list):
            value = tuple(value)
        if type(value) is not type(default):
            raise ValueError(f"{path}: {key} must be a {type(default).__name__}, "
                             f"found {value!r}")
        out[key] = value
    return cls(**out)
