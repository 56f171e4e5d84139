"""The model controller's acceptance studies: the tables of docs/control.md, as Markdown.

Every shipped gait and the trot at 0.2-1.0 m/s (12 s each), the gain-sensitivity study in
model and in servo mode, a lateral push and a heavier payload. About a minute on two cores.
    python scripts/control_study.py [--duration 12] [--skip-servo]
"""

from __future__ import annotations

import argparse
import sys

from quadsim.cli import ArgumentParser, markdown_table, run_main


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--duration", type=float, default=12.0, help="simulated time [s] (12)")
    parser.add_argument("--skip-servo", action="store_true", help="no servo gain study")

    def job(args: argparse.Namespace) -> int:
        from quadsim import studies
        from quadsim.errors import ConfigError

        if not 6.0 <= args.duration <= 60.0:
            raise ConfigError(f"--duration {args.duration:g}: valid range [6, 60] s")
        print("## Gaits and speeds (model control)\n")
        print(markdown_table(studies.gaits(args.duration)))
        for mode in ("model",) if args.skip_servo else ("model", "servo"):
            rows, worst = studies.gain_sensitivity(mode, duration=args.duration)
            print(f"\n## Gain sensitivity, {mode} mode (default trot)\n")
            print(markdown_table(rows))
            print(
                f"\nworst change over hips and knees against scale 1.0: p95 "
                f"{100 * worst['p95']:.1f}%, peak {100 * worst['peak']:.1f}%"
            )
        push, heavy = studies.robustness()
        print("\n## A 15 N s lateral push at 6 s (model control)\n")
        print(markdown_table(push))
        print("\n## 10 kg more payload (model control)\n")
        print(markdown_table(heavy))
        return 0

    return run_main(parser, argv, job)


if __name__ == "__main__":
    sys.exit(main())
