"""The trot over every shipped terrain, and the drives each one asks for: docs/terrain.md.

Runs the trot at 0.3 m/s (model control) on flat, slope_up, slope_down (12 s), stairs (15 s)
and rough (12 s), writes each run (MCAP, summary.json, drives.json) into OUT/<terrain>/ and
prints the envelope and the drive selection per terrain as Markdown (about 25 s); --variants
adds other speeds, stair sizes and rough-ground seeds (about a minute more), --cost the wall
time per simulated second on each terrain.
    python scripts/terrain_study.py [--out runs/terrain] [--speed 0.3] [--variants] [--cost]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from quadsim.cli import ArgumentParser, markdown_table, run_main


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, default=Path("runs/terrain"), help="runs/terrain")
    parser.add_argument("--speed", type=float, default=0.3, help="commanded speed [m/s] (0.3)")
    parser.add_argument(
        "--variants", action="store_true", help="also other speeds, stairs and seeds (+1 min)"
    )

    parser.add_argument("--cost", action="store_true", help="also time each terrain (+40 s)")

    def job(args: argparse.Namespace) -> int:
        from quadsim import studies
        from quadsim.errors import ConfigError

        if not (math.isfinite(args.speed) and 0.1 <= args.speed <= 0.6):
            raise ConfigError(f"--speed {args.speed:g}: valid range [0.1, 0.6] m/s")
        envelope, selection = studies.terrains(args.out, args.speed)
        print(f"## Envelope per terrain (trot {args.speed:g} m/s, whole run, worst leg)\n")
        print(markdown_table(envelope))
        print("\n## Drive per role (size_drives, whole run; need peak / continuous)\n")
        print(markdown_table(selection))
        if args.cost:
            print("\n## Wall time per simulated second (trot 0.3 m/s, 6 s runs, no logs)\n")
            print(markdown_table(studies.terrain_cost()))
        if args.variants:
            print("\n## Beyond the acceptance runs (15 s each, no logs)\n")
            print(markdown_table(studies.terrain_variants()))
        return 0

    return run_main(parser, argv, job)


if __name__ == "__main__":
    sys.exit(main())
