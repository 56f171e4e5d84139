"""Reading requirements from where the loads are: a run directory or a sweep results JSON.

:func:`load_requirements` dispatches on the path: a run directory (or its ``summary.json``)
goes to :func:`requirements_from_run` (figures from the summary, time series from the MCAP), a
results JSON to :func:`requirements_from_sweep` (worst case over the ok variants).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from quadsim.config import check_number, describe_range, spec
from quadsim.drives.requirements import (
    _SUMMARY_FIELDS,
    FailedVariant,
    Requirement,
    RequirementSet,
    _window_mask,
    requirement_from_series,
)
from quadsim.errors import ConfigError, QuadsimError
from quadsim.params import JOINTS

SIMULATED_INERTIA_SPEC = spec(0.0, 10.0)
"""Valid range of a run's simulated rotor inertia [kg m^2], that of ``servo.rotor_inertia``."""

WINDOWS = ("whole", "steady")
"""What a run's requirements cover: every sample (start, ramps, stops: a mission's whole
life), or the steady window only."""


def _joint_figures(joints: Any, where: str) -> dict[str, dict[str, float]]:
    """Validate a summary-style ``joints`` mapping and return the four figures per joint."""
    if not isinstance(joints, Mapping):
        raise ConfigError(f"{where}: 'joints' must be a mapping of the 12 joints")
    missing = [j for j in JOINTS if j not in joints]
    if missing:
        raise ConfigError(
            f"{where}: joint {missing[0]!r} missing; valid joints: {', '.join(JOINTS)}"
        )
    out: dict[str, dict[str, float]] = {}
    for j in JOINTS:
        entry = joints[j]
        if not isinstance(entry, Mapping):
            raise ConfigError(f"{where}: joints.{j} must be a mapping")
        figs = {}
        for key, attr in _SUMMARY_FIELDS.items():
            value = entry.get(key)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"{where}: joints.{j}.{key} = {value!r}; must be a number >= 0")
            check_number(float(value), f"{where}: joints.{j}.{key}", spec(0.0))
            figs[attr] = float(value)
        out[j] = figs
    return out


def requirements_from_run(run_dir: str | Path, window: str = "whole") -> RequirementSet:
    """Per-joint requirements of one run directory written by ``scripts/run_trot.py``.

    The figures are read from ``summary.json`` (``whole_run``, or ``joints`` for the steady
    window); the operating points and the time series that the reflected-inertia term needs
    (velocity, torque, and the acceleration differentiated from the whole log) come from the
    run's MCAP over the same window when the MCAP is there (else the envelope check and the
    inertia term are skipped and the report says so). Over the whole run the peak requirement
    is that of the worst phase and the RMS that of the whole duty cycle.
    The rotor the run simulated per joint, summary key ``rotor_inertia_kgm2`` (zeros when the
    key is absent, as in summaries written before it existed), becomes each requirement's
    ``simulated_inertia_kgm2``.

    Raises:
      ConfigError: No such directory, no or malformed summary.json (a ``rotor_inertia_kgm2``
        that is not the 12 joints' finite inertias in [0, 10] kg m^2 included), unreadable
        MCAP.
    """
    if window not in WINDOWS:
        raise ConfigError(f"window = {window!r}; valid: {', '.join(repr(w) for w in WINDOWS)}")
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(f"{run_dir}: no such run directory")
    summary_path = run_dir / "summary.json"
    summary = _read_json(summary_path)
    if not isinstance(summary, Mapping):
        raise ConfigError(f"{summary_path}: not a run summary (expected a JSON object)")
    key = "whole_run" if window == "whole" else "joints"
    if key not in summary:
        raise ConfigError(
            f"{summary_path}: no '{key}' figures (a summary written before they existed); "
            "size with --window steady, or run it again"
        )
    figs = _joint_figures(summary.get(key), str(summary_path))
    phases = tuple(
        (str(p["name"]), float(p["t_start_s"]), float(p["t_end_s"]))
        for p in summary.get("phases", [])
        if isinstance(p, Mapping) and {"name", "t_start_s", "t_end_s"} <= set(p)
    )
    rotor = simulated_inertia(summary, str(summary_path))
    from_series: dict[str, Requirement] = {}
    samples = 0
    mcap = _find_mcap(run_dir)
    source = f"{run_dir} (summary.json"
    if mcap is not None:
        time, speed, torque = _series(mcap)
        span = [float(time[0]), float(time[-1])] if len(time) else None
        bounds = summary.get("steady_window_s") if window == "steady" else span
        if (
            not isinstance(bounds, list | tuple)
            or len(bounds) != 2
            or not all(isinstance(x, int | float) and math.isfinite(x) for x in bounds)
        ):
            raise ConfigError(
                f"{summary_path}: steady_window_s must be [t0, t1] in seconds"
                + (
                    " (the run has no steady window: size it with --window whole)"
                    if bounds is None
                    else ""
                )
            )
        win = (float(bounds[0]), float(bounds[1]))
        _window_mask(time, win, str(mcap))  # names the file when the window misses the log
        for k, j in enumerate(JOINTS):
            from_series[j] = requirement_from_series(
                j, time, speed[:, k], torque[:, k], window=win, simulated_inertia=rotor[j]
            )
        samples = from_series[JOINTS[0]].samples
        source += f" + {mcap.name}, {samples} samples in {win[0]:.2f}-{win[1]:.2f} s"
    source += ")"
    reqs = []
    for j in JOINTS:
        # The summary's figures are the requirement as simulated (rigid-body, or with the run's
        # rotor); the series (which reproduces them to round-off) gives the operating points
        # and the inertia term.
        r = from_series.get(j)
        reqs.append(
            Requirement(
                name=j,
                operating_points=r.operating_points if r else (),
                samples=r.samples if r else 0,
                reflected_inertia_kgm2=rotor[j],
                simulated_inertia_kgm2=rotor[j],
                series=r.series if r else None,
                **figs[j],
            )
        )
    what = "whole run" if window == "whole" else "steady window"
    return RequirementSet(tuple(reqs), f"{source}, {what}", "run", phases=phases, window=window)


def simulated_inertia(summary: Mapping[str, Any], where: str) -> dict[str, float]:
    """The rotor inertia a run simulated per joint, from its summary [kg m^2].

    Args:
      summary: The parsed summary.json.
      where: The file, for the error messages.

    Returns:
      {joint: J_run} for the 12 joints; zeros when the summary has no ``rotor_inertia_kgm2``
      (a rigid-body run from before the key existed).

    Raises:
      ConfigError: The key is not a mapping of the 12 joints, or a value is not a finite
        number in [0, 10] kg m^2 (the range of ``servo.rotor_inertia``).
    """
    key = "rotor_inertia_kgm2"
    raw = summary.get(key)
    if raw is None:
        return dict.fromkeys(JOINTS, 0.0)
    if not isinstance(raw, Mapping):
        raise ConfigError(
            f"{where}: {key} must be a mapping of the 12 joints to kg m^2, got {type(raw).__name__}"
        )
    missing = [j for j in JOINTS if j not in raw]
    if missing:
        raise ConfigError(f"{where}: {key}.{missing[0]} missing; valid joints: {', '.join(JOINTS)}")
    out = {}
    for j in JOINTS:
        value = raw[j]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(
                f"{where}: {key}.{j} = {value!r}; must be a number, valid range "
                f"{describe_range(SIMULATED_INERTIA_SPEC)} kg m^2"
            )
        check_number(float(value), f"{where}: {key}.{j}", SIMULATED_INERTIA_SPEC)
        out[j] = float(value)
    return out


def _find_mcap(run_dir: Path) -> Path | None:
    found = sorted(p for p in run_dir.glob("*.mcap") if ".INCOMPLETE" not in p.name)
    if not found:
        return None
    preferred = run_dir / "trot.mcap"
    return preferred if preferred in found else found[0]


def _series(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time (N,), velocity (N, 12), effort (N, 12)) of a run's MCAP, the whole log."""
    from quadsim.mcap_log import read_mcap  # the MCAP reader is only needed for runs

    try:
        data = read_mcap(path)
    except QuadsimError as exc:
        raise ConfigError(str(exc)) from None
    time = data.get("time")
    vel, eff = data.get("velocity"), data.get("effort")
    if time is None or vel is None or eff is None or vel.ndim != 2 or vel.shape[1] != len(JOINTS):
        raise ConfigError(f"{path}: no /joint_states with {len(JOINTS)} joints")
    if len(time) < 2 or not np.all(np.diff(time) > 0.0):
        raise ConfigError(
            f"{path}: /joint_states needs >= 2 samples at strictly increasing times to "
            "differentiate the velocity"
        )
    return np.asarray(time, dtype=float), np.asarray(vel, float), np.asarray(eff, float)


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None


def requirements_from_sweep(path: str | Path) -> RequirementSet:
    """Per-joint worst case over the ok variants of a sweep results JSON.

    The file is a list of variants (or ``{"variants": [...]}``), each a mapping with
    ``"status"`` (``"ok"`` or ``"failed"``) and, when ok, ``"joints"`` in the summary.json
    format (``scripts/sweep.py`` writes such a ``results.json``). A variant is named by its
    ``name``, ``label`` or ``id`` key, else by its index, followed by its parameter ``values``.
    Failed variants are returned for the report; their loads are unknown, so the sizing holds
    only for the variants that ran. A sweep has no time series, so no inertia term is added
    to its figures (J_run is taken as 0); a row's ``rotor_inertia_kgm2`` says which rotor the
    variant simulated, whose J qdd its figures then already hold.

    Raises:
      ConfigError: Malformed file, a malformed ok variant, or no ok variant at all.
    """
    path = Path(path)
    doc = _read_json(path)
    variants = doc.get("variants") if isinstance(doc, Mapping) else doc
    if not isinstance(variants, list):
        raise ConfigError(f"{path}: a sweep result must be a list of variants")
    ok: list[tuple[str, dict[str, dict[str, float]]]] = []
    failed: list[FailedVariant] = []
    for i, v in enumerate(variants):
        if not isinstance(v, Mapping):
            raise ConfigError(f"{path}: variant [{i}] must be a mapping")
        name = _variant_name(v, i)
        status = v.get("status")
        if status == "failed":
            reason = v.get("error") or v.get("reason") or v.get("message") or "no reason recorded"
            failed.append(FailedVariant(name, str(reason)))
        elif status == "ok":
            ok.append((name, _joint_figures(v.get("joints"), f"{path}: {name}")))
        else:
            raise ConfigError(
                f"{path}: {name}.status = {status!r} is not valid; one of 'ok', 'failed'"
            )
    if not ok:
        raise ConfigError(
            f"{path}: no ok variant to size from ({len(failed)} failed, {len(variants)} in all)"
        )
    reqs = []
    for j in JOINTS:
        values: dict[str, float] = {}
        worst: list[tuple[str, str]] = []
        for attr in _SUMMARY_FIELDS.values():
            name, figs = max(ok, key=lambda item, a=attr: item[1][j][a])
            values[attr] = figs[j][attr]
            worst.append((attr, name))
        reqs.append(Requirement(name=j, worst_case_from=tuple(worst), **values))
    source = f"{path} (sweep: worst case over {len(ok)} ok variant(s), {len(failed)} failed)"
    return RequirementSet(tuple(reqs), source, "sweep", len(ok), tuple(failed))


def _variant_name(v: Mapping[str, Any], index: int) -> str:
    """A sweep variant's name for the report.

    ``name`` or ``label``, else ``#id`` (scripts/sweep.py rows), else ``variant[i]``; with the
    variant's parameter ``values`` appended so the report says which design it was.
    """
    for key in ("name", "label"):
        if v.get(key) not in (None, ""):
            name = str(v[key])
            break
    else:
        name = f"#{v['id']}" if v.get("id") not in (None, "") else f"variant[{index}]"
    values = v.get("values")
    if isinstance(values, Mapping) and values:
        shown = ", ".join(
            f"{k}={x:g}" if isinstance(x, int | float) else f"{k}={x}" for k, x in values.items()
        )
        name += f" ({shown})"
    return name


def load_requirements(path: str | Path, window: str = "whole") -> RequirementSet:
    """Requirements from a run directory, a run's summary.json, or a sweep results JSON.

    ``window`` ('whole' or 'steady') says what a run's requirements cover; a sweep's rows
    hold their steady figures.
    """
    path = Path(path)
    if path.is_dir():
        return requirements_from_run(path, window)
    if not path.exists():
        raise ConfigError(f"{path}: no such run directory or sweep results file")
    if path.name == "summary.json":
        return requirements_from_run(path.parent, window)
    return requirements_from_sweep(path)
