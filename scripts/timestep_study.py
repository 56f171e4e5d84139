"""Timestep convergence of the default trot's torque envelope (docs/performance.md).

Runs the 8 s trot at each step, halving from --largest down to --smallest, and prints the worst
change over joints of peak, p95 and RMS between each step and half of it, and against the
smallest step.
    python scripts/timestep_study.py [--largest 1e-3] [--smallest 3.125e-5] [--params FILE]
        [--control model|servo]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from quadsim.cli import ArgumentParser, run_main


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--largest", type=float, default=1e-3, help="largest step [s]")
    parser.add_argument("--smallest", type=float, default=3.125e-5, help="smallest step [s]")
    parser.add_argument("--duration", type=float, default=8.0, help="simulated time [s]")
    parser.add_argument("--params", type=Path, default=None, help="robot parameters (TOML)")
    parser.add_argument(
        "--control",
        choices=("model", "servo"),
        default=None,
        help="control mode (default: the trot's, model)",
    )

    def job(args: argparse.Namespace) -> int:
        from quadsim import timestep
        from quadsim.errors import ConfigError
        from quadsim.params import load_params

        if not 1e-5 <= args.smallest < args.largest <= 0.01:
            raise ConfigError(
                f"--smallest {args.smallest:g} / --largest {args.largest:g}: valid "
                "1e-5 <= smallest < largest <= 0.01 s"
            )
        if not 1.0 < args.duration <= 60.0:
            raise ConfigError(f"--duration {args.duration:g}: valid range (1, 60] s")
        params = load_params(args.params)
        steps = [args.largest]
        while steps[-1] / 2 >= args.smallest * (1 - 1e-9):
            steps.append(steps[-1] / 2)
        runs = []
        for dt in steps:
            runs.append(timestep.run_at(dt, params, duration=args.duration, mode=args.control))
            r = runs[-1]
            print(
                f"{dt * 1e6:9.3f} us: {r.steps_per_second:8,.0f} steps/s, "
                f"mean speed {r.mean_speed:.3f} m/s",
                flush=True,
            )

        def row(a: timestep.EnvelopeRun, b: timestep.EnvelopeRun, note: str = "") -> None:
            c = timestep.change(a, b)
            print(
                f"  {a.timestep * 1e6:9.3f} vs {b.timestep * 1e6:9.3f} us{note}: "
                f"{100 * c['peak_Nm']:5.1f} / {100 * c['p95_Nm']:4.1f} / {100 * c['rms_Nm']:4.1f} %"
            )

        print("worst change over joints (peak / p95 / RMS):")
        for a, b in zip(runs, runs[1:], strict=False):
            row(a, b)
        for a in runs[:-1]:
            row(a, runs[-1], " (finest)")
        return 0

    return run_main(parser, argv, job)


if __name__ == "__main__":
    sys.exit(main())
