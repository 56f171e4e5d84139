"""Simulate a gait on the virtual prototype and write MCAP, Rerun and summary files.

A thin wrapper of ``quadsim run`` (:mod:`quadsim.commands.run`), kept so
``python scripts/run_trot.py`` works from a checkout.
"""

from __future__ import annotations

import sys

from quadsim.commands.run import main

if __name__ == "__main__":
    sys.exit(main())
