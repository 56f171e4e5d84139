"""Regenerate tests/data/trot_envelope.json, the golden torque envelope of the default trot.

Run it only when a change of the envelope is intended, and say why in the commit:
    python scripts/update_envelope.py
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from quadsim.cli import ArgumentParser, run_main
from quadsim.params import REPO_ROOT

GOLDEN = REPO_ROOT / "tests" / "data" / "trot_envelope.json"
DURATION = 8.0
"""Simulated seconds; tests/conftest.py::trot_record runs the same."""


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, default=GOLDEN)

    def job(args: argparse.Namespace) -> int:
        from quadsim import analysis, gait, locomotion, model
        from quadsim.params import load_params

        g = gait.load_gait("trot")
        scene = model.load_scene(actuation=locomotion.ACTUATION[g.control.mode])
        rec = locomotion.run_gait(scene, g, DURATION, load_params())
        doc = {
            "about": "Golden torque envelope of the default trot (gaits/trot.toml, "
            f"{DURATION:g} s, steady window, {g.control.mode} control). Regenerate: "
            "python scripts/update_envelope.py",
            "duration_s": DURATION,
            "joints": analysis.envelope(rec),
            # The start as well: issue #9 guards the whole run, not only its steady part.
            "whole_run": analysis.envelope(rec, slice(None)),
        }
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
        print(f"wrote {args.out}")
        return 0

    return run_main(parser, argv, job)


if __name__ == "__main__":
    sys.exit(main())
