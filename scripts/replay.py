"""Replay a saved run offline in the Rerun viewer (from its .rrd, or rebuilt from its MCAP).

A thin wrapper of ``quadsim replay`` (:mod:`quadsim.commands.replay`), kept so
``python scripts/replay.py`` works from a checkout.
"""

from __future__ import annotations

import sys

from quadsim.commands.replay import main

if __name__ == "__main__":
    sys.exit(main())
