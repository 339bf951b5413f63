"""Node parameters: declared once from a frozen dataclass, typed, validated, fixed at start.

``declare(node, Params)`` declares every field with its default (so the type is fixed and a
YAML value of the wrong type is refused by rclpy), reads them back into the dataclass and
runs its ``validate()``; a bad value raises :class:`ParameterError` naming the parameter,
what was expected and what was found.

The nodes read their parameters once, when they start (a checkpoint, a mode, a topic's
QoS cannot change under a running pipeline), so a change at run time (`ros2 param set`) is
refused with a reason, and the parameter keeps the value the node runs with: a value that
``validate()`` or the field's type rejects is refused with what was wrong; a good one with
how to apply it (restart the node with it). Parameters that are not the dataclass's
(rclpy's own, such as ``use_sim_time``) are left to rclpy.
"""

from __future__ import annotations

import dataclasses
from dataclasses import fields
from typing import TypeVar

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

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
    # after the declarations: rclpy runs these callbacks on declared values too
    node.add_on_set_parameters_callback(
        lambda changes: refuse_changes(node.get_name(), params, changes))
    return params


def refuse_changes(node_name: str, params, changes: list[Parameter]) -> SetParametersResult:
    """The answer to a run-time change of ``params`` (the values the node runs with)."""
    own = {f.name for f in fields(params)}
    mine = [p for p in changes if p.name in own]
    if not mine:
        return SetParametersResult(successful=True)
    reasons = []
    for p in mine:
        current = getattr(params, p.name)
        value = tuple(p.value) if isinstance(current, tuple) and p.value is not None else p.value
        problem = _check(params, p.name, value)
        keeps = f"{node_name} keeps {p.name} = {current!r}"
        if problem:
            reasons.append(f"{problem}; {keeps}")
        else:
            reasons.append(f"{p.name} is read when the node starts; {keeps} (restart it with "
                           f"--ros-args -p {p.name}:={_literal(value)} to change it)")
    return SetParametersResult(successful=False, reason="; ".join(reasons))


def _check(params, name: str, value) -> str | None:
    """What is wrong with ``name = value`` (None: nothing)."""
    current = getattr(params, name)
    if type(value) is not type(current) and not (isinstance(current, float)
                                                 and isinstance(value, int)):
        return (f"{name} must be a {type(current).__name__}, found {value!r} "
                f"({type(value).__name__})")
    try:
        candidate = dataclasses.replace(params, **{name: value})
    except (TypeError, ValueError) as exc:
        return str(exc)
    return candidate.validate() if hasattr(candidate, "validate") else None


def _literal(value) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (tuple, list)):
        return "[" + ",".join(map(_literal, value)) + "]"
    return str(value)
