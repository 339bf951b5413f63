"""Frozen dataclass configs read from YAML, with every key and type checked.

A field whose default is itself a dataclass (``PPOConfig.env``, ``EnvConfig.failsafe``,
``FinetuneConfig.ppo``) is a nested mapping in the file; what a file leaves out keeps the
default, at every level.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import yaml


def from_yaml(cls, path: str | Path):
    """An instance of the dataclass ``cls`` from a YAML mapping of some of its fields."""
    raw = yaml.safe_load(Path(path).read_text()) or {}
    return from_mapping(cls(), raw, str(path))


def from_mapping(default, raw, where: str):
    """``default`` (a dataclass instance) with the settings of the mapping ``raw`` in place of
    its own; ValueError naming ``where`` and the key for an unknown key or a wrong type."""
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: expected a mapping of settings, found "
                         f"{type(raw).__name__}")
    known = {f.name for f in dataclasses.fields(default)}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ValueError(f"{where}: unknown keys {unknown}; expected some of {sorted(known)}")
    out = {}
    for key, value in raw.items():
        current = getattr(default, key)
        if dataclasses.is_dataclass(current):
            out[key] = from_mapping(current, value, f"{where}: {key}")
            continue
        if current is None:  # an optional setting: None or a number
            if value is not None and (isinstance(value, bool)
                                      or not isinstance(value, (int, float))):
                raise ValueError(f"{where}: {key} must be a number or null, found {value!r}")
            out[key] = None if value is None else float(value)
            continue
        if isinstance(current, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(current, tuple) and isinstance(value, list):
            value = tuple(value)
        if type(value) is not type(current):
            raise ValueError(f"{where}: {key} must be a {type(current).__name__}, "
                             f"found {value!r}")
        out[key] = value
    return dataclasses.replace(default, **out)
