"""Design study: vary gait and model parameters, run the variants in parallel, tabulate envelopes.

Examples:
    python scripts/sweep.py --param speed=0.2:0.5:5 --param step_height=0.04:0.08:3
    python scripts/sweep.py --param speed=0.2:0.5 --param payload_mass=4:10 --lhs 50
    python scripts/sweep.py --spec study.toml
Writes OUT/results.json (readable by scripts/size_drives.py) and OUT/results.csv.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from quadsim.cli import ArgumentParser, run_main
from quadsim.config import from_mapping
from quadsim.errors import ConfigError
from quadsim.sweep import (
    AXES,
    SweepOptions,
    SweepSpec,
    load_spec,
    parse_axis,
    run_sweep,
    write_results,
)


def main(argv: list[str] | None = None) -> int:
    """Run the command on ``argv`` (default: the process's arguments); the exit code."""
    parser = ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        help=f"name=low:high[:count]; names: {', '.join(AXES)}",
    )
    parser.add_argument("--spec", type=Path, help="sweep TOML instead of --param")
    parser.add_argument("--lhs", type=int, help="Latin hypercube with this many variants")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=6.0, help="per variant [s] (6)")
    parser.add_argument("--gait", default="trot")
    parser.add_argument("--params", type=Path, help="robot parameter file")
    parser.add_argument("--workers", type=int, help="processes (default: one per core)")
    parser.add_argument("--out", type=Path, default=Path("runs/sweep"))
    parser.add_argument("--quiet", action="store_true")

    def job(args: argparse.Namespace) -> int:
        if args.spec and args.param:
            raise ConfigError("give --spec or --param, not both")
        if args.spec:
            sweep = load_spec(args.spec)
        else:
            if not args.param:
                raise ConfigError(
                    f"nothing to sweep: give --param name=low:high[:count] "
                    f"(names: {', '.join(AXES)}) or --spec FILE"
                )
            fields = {
                "duration": args.duration,
                "gait": args.gait,
                "seed": args.seed,
                "params": str(args.params or ""),
            }
            if args.lhs is not None:
                fields.update(method="lhs", samples=args.lhs)
            base = from_mapping(SweepOptions, fields)
            sweep = SweepSpec(axes=tuple(parse_axis(p) for p in args.param), **vars(base))
        if args.workers is not None and args.workers < 1:
            raise ConfigError(f"--workers = {args.workers}; valid: integer >= 1")
        rows = run_sweep(sweep, args.workers, progress=not args.quiet)
        jpath, cpath = write_results(rows, args.out)
        failed = [r for r in rows if r["status"] != "ok"]
        print(f"{len(rows)} variants, {len(rows) - len(failed)} ok, {len(failed)} failed")
        for r in failed:
            print(f"  variant {r['id']} {r['values']}: {r['error']}")
        print(f"wrote {jpath}\nwrote {cpath}")
        return 0

    return run_main(parser, argv, job)
