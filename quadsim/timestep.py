"""Timestep convergence of the torque envelope (issue #6: the largest step within 2%).

Servo mode: docs/performance.md; model mode (the default trot's): docs/control.md.

The envelope (peak, p95 and RMS of |tau| per joint over the steady gait, ``analysis.envelope``)
of an 8 s default trot is compared between a step and half that step; the worst relative
change over the 12 joints is reported per statistic. docs/performance.md holds the table
``python scripts/timestep_study.py`` prints.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

from quadsim import analysis, locomotion
from quadsim import gait as gait_mod
from quadsim import model as model_mod
from quadsim.params import RobotParams, load_params

FINE_TIMESTEP = 6.25e-5
"""The largest step whose envelope stays within 2% of the one at half the step [s]
(measured 0.8 / 0.4 / 0.1% peak / p95 / RMS; 0.125 ms vs 62.5 us moves by 2.1 / 1.0 / 0.7%).
``models/fine.toml`` runs at it."""


@dataclass(frozen=True)
class EnvelopeRun:
    """One run of the study."""

    timestep: float
    """Integration step [s]."""
    envelope: dict[str, dict[str, float]]
    """Per joint: peak_Nm, p95_Nm, rms_Nm."""
    mean_speed: float
    """Mean forward speed over the steady gait [m/s]."""
    steps_per_second: float
    """Simulation speed of the run, recording included [steps/s]."""


def run_at(
    timestep: float,
    params: RobotParams | None = None,
    gait: str = "trot",
    duration: float = 8.0,
    mode: str | None = None,
) -> EnvelopeRun:
    """Simulate ``gait`` for ``duration`` on the robot built at ``timestep``.

    ``mode`` ('model' or 'servo') overrides the gait's control mode; the model controller keeps
    its rate (500 Hz) whatever the step, so only the integration is refined.
    """
    p = params if params is not None else load_params()
    p = p.replace(sim=dataclasses.replace(p.sim, timestep=timestep))
    g = gait_mod.load_gait(gait)
    mode = mode if mode is not None else g.control.mode
    model = model_mod.compile_scene(p, actuation=locomotion.ACTUATION[mode])
    t = time.perf_counter()
    rec = locomotion.run_gait(model, g, duration, p, mode=mode)
    wall = time.perf_counter() - t
    return EnvelopeRun(timestep, analysis.envelope(rec), analysis.mean_speed(rec), len(rec) / wall)


def change(coarse: EnvelopeRun, fine: EnvelopeRun) -> dict[str, float]:
    """Worst relative change over joints, per statistic, from ``fine`` to ``coarse`` [-]."""
    a, b = coarse.envelope, fine.envelope
    stats = next(iter(a.values()))
    return {k: max(abs(a[j][k] - b[j][k]) / b[j][k] for j in a) for k in stats}


def envelope_change(
    timestep: float,
    params: RobotParams | None = None,
    duration: float = 8.0,
    mode: str | None = None,
) -> dict[str, float]:
    """Worst relative change of the envelope from ``timestep`` to half of it [-]."""
    return change(
        run_at(timestep, params, duration=duration, mode=mode),
        run_at(timestep / 2, params, duration=duration, mode=mode),
    )
