"""Node parameters: declared once from a frozen dataclass, typed, validated.

``declare(node, Params)`` declares every field with its default (so the type is fixed and a
YAML value of the wrong type is refused by rclpy), reads them back into the dataclass and
runs its ``validate()``; a bad value raises :class:`ParameterError` naming the parameter,
what was expected and what was found.
"""

from __future__ import annotations

from dataclasses import fields
from typing import TypeVar

from rclpy.node import Node

T = TypeVar("T")


class ParameterError(ValueError):
    pass


def declare(node: Node, cls: type[T]) -> T:
    defaults = cls()
    values = {}
    for f in fields(cls):
        default = getattr(defaults, f.name)
        if isinstance(default, tuple):
            default = list(default)
        param = node.declare_parameter(f.name, default)
        value = param.value
        values[f.name] = tuple(value) if isinstance(getattr(defaults, f.name), tuple) else value
    params = cls(**values)
    problem = params.validate() if hasattr(params, "validate") else None
    if problem:
        raise ParameterError(f"{node.get_name()}: {problem}")
    return params
