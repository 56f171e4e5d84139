"""Design studies: many variants of gait and model parameters, simulated in parallel.

A sweep is a set of axes (parameter, low, high, count) combined as a full grid or sampled as a
Latin hypercube; each variant builds its model, runs the gait, and reports its torque envelope.
Variants run in worker processes (simulation and model compilation hold the GIL in parts); a
failed variant is reported in the table with its error and does not stop the others.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import json
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadsim.config import from_mapping, read_toml, spec
from quadsim.errors import ConfigError, QuadsimError
from quadsim.params import JOINTS
from quadsim.progress import Progress

GAIT_AXES = ("speed", "period", "step_height", "stance_height", "step_length", "duty_factor")
MODEL_AXES = ("payload_mass", "friction")
AXES = GAIT_AXES + MODEL_AXES
"""Parameters a sweep may vary: gait fields [SI], payload mass [kg], floor friction [-]."""


@dataclass(frozen=True)
class Axis:
    """One swept parameter."""

    name: str = field(metadata=spec(choices=AXES))
    """Parameter name (one of ``AXES``)."""
    low: float = field(metadata=spec())
    """Lowest value [SI]."""
    high: float = field(metadata=spec())
    """Highest value [SI]."""
    count: int = field(default=3, metadata=spec(1, 1000))
    """Grid points on this axis (ignored by a Latin hypercube)."""


@dataclass(frozen=True)
class SweepSpec:
    """A whole study."""

    axes: tuple[Axis, ...]
    """Swept parameters."""
    method: str = field(default="grid", metadata=spec(choices=("grid", "lhs")))
    """Full grid or Latin hypercube."""
    samples: int = field(default=50, metadata=spec(1, 100000))
    """Number of Latin-hypercube variants."""
    seed: int = field(default=0, metadata=spec(0, 2**32 - 1))
    """Random seed of the Latin hypercube (the study is reproducible)."""
    duration: float = field(default=6.0, metadata=spec(0.0, 600.0, lo_open=True))
    """Simulated time per variant [s]."""
    gait: str = "trot"
    """Gait file or shipped gait name."""
    params: str = ""
    """Robot parameter file ('' = models/quadruped.toml)."""


def parse_axis(text: str) -> Axis:
    """``name=low:high[:count]`` from the command line."""
    try:
        name, rng = text.split("=", 1)
        parts = [float(x) for x in rng.split(":")]
    except ValueError:
        raise ConfigError(
            f"--param {text!r}: expected name=low:high[:count], e.g. speed=0.2:0.5:4"
        ) from None
    if len(parts) not in (2, 3):
        raise ConfigError(f"--param {text!r}: expected name=low:high[:count]")
    count = parts[2] if len(parts) == 3 else 3
    if count != int(count):
        raise ConfigError(f"--param {text!r}: count must be an integer >= 1")
    return check_axis(
        from_mapping(
            Axis,
            {"name": name.strip(), "low": parts[0], "high": parts[1], "count": int(count)},
            prefix="param",
        )
    )


def check_axis(axis: Axis) -> Axis:
    """Reject empty or reversed ranges."""
    if axis.high < axis.low:
        raise ConfigError(f"{axis.name}: high = {axis.high} < low = {axis.low}; valid: low <= high")
    if axis.count > 1 and axis.high == axis.low:
        raise ConfigError(f"{axis.name}: low == high with count = {axis.count}; use count = 1")
    return axis


def load_spec(path: str | Path) -> SweepSpec:
    """Read a sweep TOML: top-level fields of :class:`SweepSpec` and ``[[axes]]`` tables."""
    doc = dict(read_toml(path))
    axes = doc.pop("axes", [])
    if not isinstance(axes, list) or not axes:
        raise ConfigError(f"{path}: needs at least one [[axes]] table (name, low, high, count)")
    try:
        parsed = tuple(
            check_axis(from_mapping(Axis, a, prefix=f"axes[{i}]")) for i, a in enumerate(axes)
        )
        base = from_mapping(SweepOptions, doc)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return SweepSpec(axes=parsed, **dataclasses.asdict(base))


@dataclass(frozen=True)
class SweepOptions:
    """The scalar fields of :class:`SweepSpec`, validated on their own (file or CLI)."""

    method: str = field(default="grid", metadata=SweepSpec.__dataclass_fields__["method"].metadata)
    """Full grid or Latin hypercube."""
    samples: int = field(default=50, metadata=SweepSpec.__dataclass_fields__["samples"].metadata)
    """Number of Latin-hypercube variants."""
    seed: int = field(default=0, metadata=SweepSpec.__dataclass_fields__["seed"].metadata)
    """Latin-hypercube seed."""
    duration: float = field(
        default=6.0, metadata=SweepSpec.__dataclass_fields__["duration"].metadata
    )
    """Simulated time per variant [s]."""
    gait: str = "trot"
    """Gait file or shipped gait name."""
    params: str = ""
    """Robot parameter file ('' = models/quadruped.toml)."""


def variants(sweep: SweepSpec) -> list[dict[str, float]]:
    """The parameter values of every variant, in a fixed order."""
    names = [a.name for a in sweep.axes]
    if len(set(names)) != len(names):
        raise ConfigError(f"axes repeat a parameter: {names}")
    if {"speed", "step_length"} <= set(names):
        raise ConfigError("axes: speed sets the step length; sweep speed or step_length, not both")
    if sweep.method == "grid":
        grids = [np.linspace(a.low, a.high, a.count) for a in sweep.axes]
        return [
            dict(zip(names, map(float, combo), strict=True)) for combo in itertools.product(*grids)
        ]
    rng = np.random.default_rng(sweep.seed)
    n = sweep.samples
    out = np.empty((n, len(names)))
    for j, a in enumerate(sweep.axes):
        # One sample per stratum, strata shuffled independently per axis (McKay et al. 1979).
        u = (rng.permutation(n) + rng.random(n)) / n
        out[:, j] = a.low + u * (a.high - a.low)
    return [dict(zip(names, map(float, row), strict=True)) for row in out]


def run_variant(index: int, values: dict[str, float], sweep: SweepSpec) -> dict[str, Any]:
    """Build and simulate one variant; never raises (failures become a 'failed' row)."""
    from quadsim import analysis, sim
    from quadsim import gait as gait_mod
    from quadsim import model as model_mod
    from quadsim.params import load_params

    row: dict[str, Any] = {"id": index, "values": values, "status": "ok", "error": ""}
    try:
        params = load_params(sweep.params or None)
        if "payload_mass" in values:
            m = params.mass
            payload = values["payload_mass"]
            if payload < 0:
                raise ConfigError(f"payload_mass = {payload}; valid range [0, inf) kg")
            params = params.replace(
                mass=dataclasses.replace(m, payload=payload, total=m.total - m.payload + payload)
            )
        scene = model_mod.compile_scene(params)
        if "friction" in values:
            mu = values["friction"]
            if not mu > 0:
                raise ConfigError(f"friction = {mu}; valid range (0, inf)")
            scene.geom_friction[scene.geom("floor").id, 0] = mu
        g = gait_mod.load_gait(sweep.gait)
        gait_fields = {k: v for k, v in values.items() if k in GAIT_AXES}
        overrides = {
            k: gait_fields.pop(k)
            for k in ("speed", "period", "step_height", "step_length")
            if k in gait_fields
        }
        if gait_fields:
            g = from_mapping(gait_mod.Gait, {**_gait_table(g), **gait_fields})
        g = g.with_overrides(**overrides)
        rec = sim.run(scene, g, sweep.duration, max_speed=params.servo.max_speed)
        summ = analysis.summary(rec, params.mass.total)
        row.update(
            {
                k: summ[k]
                for k in (
                    "mean_speed_mps",
                    "commanded_speed_mps",
                    "max_abs_roll_deg",
                    "max_abs_pitch_deg",
                    "weight_balance",
                    "rotor_inertia_kgm2",
                )
            }
        )
        row["joints"] = {
            j: {
                k: v[k] for k in ("peak_Nm", "p95_Nm", "rms_Nm", "peak_speed_radps", "peak_power_W")
            }
            for j, v in summ["joints"].items()
        }
    except QuadsimError as exc:
        row["status"], row["error"] = "failed", str(exc)
    except Exception as exc:  # a bug must not cost the other variants their results
        row["status"], row["error"] = "failed", f"{type(exc).__name__}: {exc}"
    return row


def _gait_table(g: Any) -> dict[str, Any]:
    from quadsim.config import to_mapping

    table = to_mapping(g)
    return {k: v for k, v in table.items() if v is not None}


def run_sweep(
    sweep: SweepSpec, workers: int | None = None, progress: bool = True
) -> list[dict[str, Any]]:
    """Run every variant, ``workers`` processes at a time; rows in variant order."""
    todo = variants(sweep)
    workers = workers or min(len(todo), os.cpu_count() or 1)
    if workers < 1:
        raise ConfigError(f"workers = {workers}; valid: integer >= 1")
    rows: list[dict[str, Any] | None] = [None] * len(todo)
    bar = Progress(len(todo), unit="variants", desc="sweep", enabled=progress)

    def report(done: int) -> None:
        bar.update(done)

    if workers == 1:
        for i, values in enumerate(todo):
            rows[i] = run_variant(i, values, sweep)
            report(i + 1)
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(run_variant, i, v, sweep): i for i, v in enumerate(todo)}
            for done, f in enumerate(as_completed(futures), 1):
                rows[futures[f]] = f.result()
                report(done)
    bar.close()
    return [r for r in rows if r is not None]


def _write_atomic(path: Path, text: str) -> None:
    """Write under a temporary name and rename: a killed sweep leaves no complete-looking file."""
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(text)
    tmp.replace(path)


def write_results(rows: list[dict[str, Any]], out_dir: str | Path) -> tuple[Path, Path]:
    """``results.json`` (the list of rows, readable by size_drives.py) and ``results.csv``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jpath = out_dir / "results.json"
    _write_atomic(jpath, json.dumps(rows, indent=2, sort_keys=True) + "\n")
    axes = sorted({k for r in rows for k in r["values"]})
    stats = ("peak_Nm", "p95_Nm", "rms_Nm")
    header = [
        "id",
        *axes,
        "status",
        "error",
        "mean_speed_mps",
        "max_abs_roll_deg",
        "max_abs_pitch_deg",
    ] + [f"{j}.{s}" for j in JOINTS for s in stats]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        ok = r["status"] == "ok"
        w.writerow(
            [r["id"], *[r["values"].get(a, "") for a in axes], r["status"], r["error"]]
            + [r.get(k, "") for k in ("mean_speed_mps", "max_abs_roll_deg", "max_abs_pitch_deg")]
            + [r["joints"][j][s] if ok else "" for j in JOINTS for s in stats]
        )
    cpath = out_dir / "results.csv"
    _write_atomic(cpath, buf.getvalue())
    return jpath, cpath
