"""Simulate a gait on the virtual prototype and write MCAP, Rerun and summary files.

Example: python scripts/run_trot.py --duration 10 --out runs/trot
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from quadsim.cli import ArgumentParser, run_main
from quadsim.control.config import GAIN_SCALE_RANGE, MODES
from quadsim.errors import ConfigError
from quadsim.gait import load_gait
from quadsim.mission import load_mission
from quadsim.runner import format_table, run
from quadsim.terrain import Terrain, load_terrain

DEFAULT_OUT = Path("runs/trot")


def _parser() -> ArgumentParser:
    p = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--duration", type=float, default=None, help="simulated time [s] (10)")
    p.add_argument("--gait", default="trot", help="gait file or shipped gait name (trot)")
    p.add_argument(
        "--params",
        type=Path,
        default=None,
        help="robot parameter file (default: models/quadruped.toml)",
    )
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder (runs/trot)")
    p.add_argument("--speed", type=float, help="commanded speed [m/s]: sets the step length")
    p.add_argument("--step-length", type=float, help="step length [m]")
    p.add_argument(
        "--period",
        type=float,
        help="gait period [s]; keeps the step length, so it changes the speed",
    )
    p.add_argument("--step-height", type=float, help="swing height [m]")
    p.add_argument("--record-every", type=int, default=1, help="keep every k-th step (1)")
    p.add_argument("--no-mcap", action="store_true", help="do not write the MCAP file")
    p.add_argument("--no-rerun", action="store_true", help="do not write the .rrd file")
    p.add_argument("--spawn", action="store_true", help="also stream to a live Rerun viewer")
    p.add_argument("--overwrite", action="store_true", help="replace another run's files in --out")
    p.add_argument(
        "--control",
        choices=MODES,
        help="control mode: 'model' (closed-loop torque controller) or 'servo' (position "
        "servos on the gait's setpoints); default: the gait file's [control] mode",
    )
    p.add_argument(
        "--gain-scale",
        type=float,
        default=1.0,
        help=f"multiply every feedback gain of the active controller "
        f"[{GAIN_SCALE_RANGE[0]:g}, {GAIN_SCALE_RANGE[1]:g}] (1)",
    )
    p.add_argument(
        "--push",
        metavar="T:FY",
        help="lateral impulse FY [N s] on the trunk at time T [s] (model control), e.g. 6:15",
    )
    p.add_argument(
        "--mission",
        help="mission file or shipped mission name (missions/*.toml): stand up, gaits, speed "
        "changes, stop in one run; sets the gait and the duration",
    )
    p.add_argument(
        "--terrain",
        default="flat",
        help="terrain file or shipped terrain name (terrains/*.toml: flat, slope_up, "
        "slope_down, stairs, rough); model control (flat)",
    )
    p.add_argument("--quiet", action="store_true", help="no table, no progress bar")
    return p


def _push(text: str | None) -> tuple[float, np.ndarray] | None:
    if text is None:
        return None
    try:
        t, fy = (float(x) for x in text.split(":"))
    except ValueError:
        raise ConfigError(
            f"--push {text!r}: expected T:FY, e.g. 6:15 (time [s]:impulse [N s])"
        ) from None
    return t, np.array([0.0, fy, 0.0])


def main(argv: list[str] | None = None) -> int:
    """Run the command on ``argv`` (default: the process's arguments); the exit code."""
    parser = _parser()

    def job(args: argparse.Namespace) -> int:
        for flag in ("duration", "speed", "step_length", "period", "step_height", "gain_scale"):
            value = getattr(args, flag)
            if value is not None and not math.isfinite(value):
                raise ConfigError(f"--{flag.replace('_', '-')} = {value}; must be finite")
        mission = None
        if args.mission is not None:
            clash = [
                f
                for f in ("duration", "speed", "step_length", "period", "step_height")
                if getattr(args, f) is not None
            ]
            if clash or args.gait != "trot":
                flag = "--" + (clash[0].replace("_", "-") if clash else "gait")
                raise ConfigError(f"{flag} with --mission: the mission sets the gait and time")
            mission = load_mission(args.mission)
        duration = args.duration if args.duration is not None else 10.0
        if not duration > 0:
            raise ConfigError(f"--duration = {duration}; valid range (0, inf) s")
        if args.record_every < 1:
            raise ConfigError(f"--record-every = {args.record_every}; valid: integer >= 1")
        gait = load_gait(args.gait).with_overrides(
            speed=args.speed,
            step_length=args.step_length,
            period=args.period,
            step_height=args.step_height,
        )
        push = _push(args.push)
        terrain = Terrain(load_terrain(args.terrain))
        result = run(
            gait,
            duration,
            args.out,
            params_path=args.params,
            write_mcap=not args.no_mcap,
            write_rerun=not args.no_rerun,
            spawn=args.spawn,
            overwrite=args.overwrite,
            reusable=args.out == DEFAULT_OUT,
            record_every=args.record_every,
            progress=not args.quiet,
            control=args.control,
            gain_scale=args.gain_scale,
            push=push,
            mission=mission,
            terrain=terrain,
        )
        if not args.quiet:
            print(format_table(result.summary))
        for warning in result.summary["warnings"]:
            # The run itself worked (exit 0); its figures describe a robot that is not walking.
            print(f"warning: {warning}", file=sys.stderr)
        for kind, path in result.paths.items():
            print(f"wrote {kind}: {path}")
        return 0

    return run_main(parser, argv, job)
