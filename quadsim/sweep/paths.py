"""What a sweep axis may name: dotted paths into the robot, the gait and the controller.

A path is one number of the study's inputs:

* ``<section>.<field>`` of :class:`~quadsim.params.RobotParams` (``leg.thigh_length``,
  ``mass.payload``, ``body.length``, ``servo.frequency_hz``); a tuple field takes an element
  index, ``servo.torque_limit[2]``;
* ``gait.<field>`` of :class:`~quadsim.gait.Gait` (``gait.period``, ``gait.phase_offsets.FR``),
  and ``gait.speed``, which sets the step length for the period as ``--speed`` does;
* ``control.<gain>`` of :class:`~quadsim.control.config.ControlGains` (``control.foothold_k``,
  ``control.trunk_kp[2]``), ``control.<setting>`` of
  :class:`~quadsim.control.config.ControlConfig` (``control.force_max``) and
  ``control.gain_scale`` (``--gain-scale``);
* ``floor.friction``: the floor's sliding friction coefficient, set on the compiled scene.

The short names of the first sweeps (``speed``, ``payload_mass``, ``friction``, ...) are
aliases (:data:`ALIASES`). :func:`resolve` checks a path before anything runs.
"""

from __future__ import annotations

import dataclasses
import re
import types
import typing
from dataclasses import dataclass
from typing import Any

from quadsim.config import check_number, describe_range, spec
from quadsim.control.config import GAIN_SCALE_RANGE, ControlConfig, ControlGains
from quadsim.errors import ConfigError
from quadsim.gait import Gait
from quadsim.params import RobotParams

ALIASES: dict[str, str] = {
    "speed": "gait.speed",
    "period": "gait.period",
    "step_height": "gait.step_height",
    "stance_height": "gait.stance_height",
    "step_length": "gait.step_length",
    "duty_factor": "gait.duty_factor",
    "payload_mass": "mass.payload",
    "friction": "floor.friction",
}
"""Short names kept from the first sweeps -> their dotted path."""

SECTIONS: tuple[str, ...] = tuple(
    f.name for f in dataclasses.fields(RobotParams) if dataclasses.is_dataclass(f.default_factory())
)
"""The robot's parameter sections a path may start with (``body``, ``leg``, ``mass``, ...)."""

PREFIXES: tuple[str, ...] = (*SECTIONS, "gait", "control", "floor")
"""Every first component a path may have."""

MASS_PARTS = ("trunk", "payload", "housing", "thigh", "calf", "foot")
"""The mass budget's parts: changing one makes ``mass.total`` follow (their sum)."""

LEG_LENGTHS = ("thigh_length", "calf_length", "foot_radius")
"""Leg fields whose change moves the hip above the ground (see :func:`derived`)."""

_SPEED_SPEC = spec(0.0, 100.0)
_FRICTION_SPEC = spec(0.0, 10.0, lo_open=True)
_GAIN_SCALE_SPEC = spec(*GAIN_SCALE_RANGE)
_LAST = re.compile(r"^([A-Za-z_]\w*)(?:\[(\d+)\])?$")


@dataclass(frozen=True)
class ParamPath:
    """A resolved axis name: where its value goes and what values are valid."""

    name: str
    """The name as written (an alias or a path); rows record their values under it."""
    path: str
    """The canonical dotted path, e.g. ``mass.payload`` for ``payload_mass``."""
    target: str
    """Where the value goes: 'params' (the robot's table), 'gait' (the gait's table),
    'speed' (``Gait.with_overrides``), 'friction' (the compiled floor) or 'gain_scale'."""
    keys: tuple[str | int, ...] = ()
    """Keys into the target's table, an int for a tuple element (empty for the others)."""
    meta: dict[str, Any] = dataclasses.field(default_factory=dict, compare=False)
    """The field's range metadata (:func:`quadsim.config.spec`)."""
    integer: bool = False
    """True for an integer field: sampled values are rounded to whole numbers."""

    def check(self, value: float, what: str) -> None:
        """Raise ConfigError unless ``value`` is in the field's own range.

        Args:
          value: A bound of an axis or a fixed value [the field's unit].
          what: How to name it in the message (``'low'``, ``'value'``).
        """
        check_number(float(value), f"{self.name} {what}", self.meta)


def resolve(name: str) -> ParamPath:
    """Resolve an axis name (alias or dotted path) to where its value goes.

    Raises:
      ConfigError: Unknown prefix or field (the message lists the valid ones), a field that is
        not a number, a tuple field without an element index, or ``mass.total`` (derived).
    """
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f"axis name {name!r}: expected a dotted path such as leg.thigh_length")
    name = name.strip()
    path = ALIASES.get(name, name)
    head, _, rest = path.partition(".")
    if head not in PREFIXES or not rest:
        raise ConfigError(
            f"unknown parameter {name!r}; valid prefixes: "
            f"{', '.join(p + '.' for p in PREFIXES)} (e.g. leg.thigh_length, gait.period, "
            f"control.foothold_k, floor.friction); aliases: {', '.join(ALIASES)}"
        )
    parts = rest.split(".")
    if head == "floor":
        if parts != ["friction"]:
            raise ConfigError(f"unknown parameter {name!r}; valid: floor.friction")
        return ParamPath(name, path, "friction", meta=_FRICTION_SPEC)
    if head == "gait":
        if parts == ["speed"]:
            return ParamPath(name, path, "speed", meta=_SPEED_SPEC)
        keys, meta, integer = _field(Gait, parts, "gait", name)
        return ParamPath(name, path, "gait", keys, meta, integer)
    if head == "control":
        if parts == ["gain_scale"]:
            return ParamPath(name, path, "gain_scale", meta=_GAIN_SCALE_SPEC)
        gains = {f.name for f in dataclasses.fields(ControlGains)}
        first = _LAST.match(parts[0])
        if first and first.group(1) in gains:
            keys, meta, integer = _field(ControlGains, parts, "control", name)
            return ParamPath(name, path, "gait", ("control", "gains", *keys), meta, integer)
        if parts[0] == "gains":
            keys, meta, integer = _field(ControlGains, parts[1:], "control.gains", name)
            return ParamPath(name, path, "gait", ("control", "gains", *keys), meta, integer)
        keys, meta, integer = _field(ControlConfig, parts, "control", name, extra=sorted(gains))
        return ParamPath(name, path, "gait", ("control", *keys), meta, integer)
    if head == "mass" and parts == ["total"]:
        raise ConfigError(
            f"{name}: mass.total is the sum of the parts (trunk + payload + 4 x (housing + "
            "thigh + calf + foot), quadsim/params.py) and follows them; sweep a part instead, "
            "e.g. mass.payload"
        )
    section = typing.get_type_hints(RobotParams)[head]
    keys, meta, integer = _field(section, parts, head, name)
    return ParamPath(name, path, "params", (head, *keys), meta, integer)


def _field(
    cls: type, parts: list[str], prefix: str, name: str, extra: list[str] | None = None
) -> tuple[tuple[str | int, ...], dict[str, Any], bool]:
    """Walk ``parts`` through dataclass ``cls`` down to one number.

    Returns:
      (keys into the table, range metadata, integer field).
    """
    keys: list[str | int] = []
    where = prefix
    for depth, part in enumerate(parts):
        m = _LAST.match(part)
        hints = typing.get_type_hints(cls)
        fields = {f.name: f for f in dataclasses.fields(cls)}
        if not m or m.group(1) not in fields:
            valid = numeric_fields(cls) + (extra or [])
            raise ConfigError(
                f"unknown parameter {name!r}: {where} has no field {part!r}; valid: "
                + ", ".join(f"{where}.{v}" for v in valid)
            )
        field_name, index = m.group(1), m.group(2)
        tp = _strip_optional(hints[field_name])
        keys.append(field_name)
        last = depth == len(parts) - 1
        if dataclasses.is_dataclass(tp):
            if last or index is not None:
                raise ConfigError(
                    f"{name}: {where}.{field_name} is a table; name one of its numbers: "
                    + ", ".join(f"{where}.{field_name}.{v}" for v in numeric_fields(tp))
                )
            cls, where = tp, f"{where}.{field_name}"
            continue
        if not last:
            raise ConfigError(f"{name}: {where}.{field_name} is a number, not a table")
        meta = dict(fields[field_name].metadata)
        if typing.get_origin(tp) is tuple:
            length = meta.get("length")
            span = f"0..{length - 1}" if length else "0.."
            if index is None:
                raise ConfigError(
                    f"{name}: {where}.{field_name} has {length or 'several'} elements; name "
                    f"one, e.g. {where}.{field_name}[0] (index {span})"
                )
            if length is not None and int(index) >= length:
                raise ConfigError(
                    f"{name}: index {index} out of range; valid index {span} "
                    f"for {where}.{field_name}"
                )
            keys.append(int(index))
            (elem,) = {a for a in typing.get_args(tp) if a is not Ellipsis}
            tp = elem
        elif index is not None:
            raise ConfigError(f"{name}: {where}.{field_name} is a number, not an array")
        if tp not in (float, int) or tp is bool:
            raise ConfigError(
                f"{name}: {where}.{field_name} is not a number ({getattr(tp, '__name__', tp)}); "
                "a sweep varies numbers; valid: "
                + ", ".join(f"{where}.{v}" for v in numeric_fields(cls))
            )
        return tuple(keys), meta, tp is int
    raise ConfigError(f"{name}: incomplete path")  # parts was empty


def _strip_optional(tp: Any) -> Any:
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return args[0]
    return tp


def numeric_fields(cls: type) -> list[str]:
    """The fields of dataclass ``cls`` a path may name (tuples as ``name[i]``)."""
    out = []
    for name, tp in typing.get_type_hints(cls).items():
        tp = _strip_optional(tp)
        if tp in (float, int):
            out.append(name)
        elif typing.get_origin(tp) is tuple:
            out.append(f"{name}[i]")
        elif dataclasses.is_dataclass(tp):
            out.append(f"{name}.*")
    return out


def set_value(table: dict[str, Any], keys: tuple[str | int, ...], value: float) -> None:
    """Write ``value`` at ``keys`` into a nested table (as :func:`to_mapping` makes it)."""
    node: Any = table
    for k in keys[:-1]:
        if isinstance(k, int):
            node = node[k]
        else:
            node = node.setdefault(k, {})
    last = keys[-1]
    node[last] = value


def get_value(table: dict[str, Any], keys: tuple[str | int, ...]) -> Any:
    """The value at ``keys`` of a nested table, or None when a key is missing."""
    node: Any = table
    for k in keys:
        if isinstance(k, int):
            if not isinstance(node, list) or k >= len(node):
                return None
            node = node[k]
        elif isinstance(node, dict) and k in node:
            node = node[k]
        else:
            return None
    return node


def derived(base: dict[str, Any], table: dict[str, Any], set_paths: set[str]) -> dict[str, float]:
    """Make the robot's dependent values follow the swept ones, as ``params.py`` requires.

    * ``mass.total`` is the parts' sum (:func:`quadsim.params.validate` demands it): when a
      part changes, the total follows.
    * The hip axes keep their place in the trunk when a leg length (thigh, calf, foot radius)
      changes: ``body.standing_height`` moves by the change of the straight leg's height
      (unless it is swept or set itself), so a longer leg stands the trunk higher instead of
      pushing the hips out of the trunk's shell.

    Args:
      base: The base robot's table (``to_mapping`` of its parameters).
      table: The variant's table, changed in place.
      set_paths: Canonical paths the variant sets explicitly (never overwritten).

    Returns:
      {path: new value} of each derived value that changed.
    """
    out: dict[str, float] = {}
    mass = table["mass"]
    if any(f"mass.{p}" in set_paths for p in MASS_PARTS):
        total = (
            mass["trunk"]
            + mass["payload"]
            + 4 * (mass["housing"] + mass["thigh"] + mass["calf"] + mass["foot"])
        )
        if total != mass["total"]:
            mass["total"] = total
            out["mass.total"] = total
    if "body.standing_height" not in set_paths:
        change = sum(table["leg"][k] - base["leg"][k] for k in LEG_LENGTHS)
        if change != 0.0:
            table["body"]["standing_height"] = base["body"]["standing_height"] + change
            out["body.standing_height"] = table["body"]["standing_height"]
    return out


def describe(path: ParamPath) -> str:
    """``path [valid range]`` for a help line."""
    return f"{path.path} {describe_range(path.meta)}"
