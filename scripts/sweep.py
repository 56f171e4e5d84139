"""Design study: vary gait and model parameters, run the variants in parallel, tabulate envelopes.

A thin wrapper of ``quadsim sweep`` (:mod:`quadsim.commands.sweep`), kept so
``python scripts/sweep.py`` works from a checkout.
"""

from __future__ import annotations

import sys

from quadsim.commands.sweep import main

if __name__ == "__main__":
    sys.exit(main())
