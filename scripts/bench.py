"""Benchmark: raw MuJoCo stepping vs the whole pipeline, memory, file sizes, sweep speed-up.

A thin wrapper of ``quadsim bench`` (:mod:`quadsim.commands.bench`), kept so
``python scripts/bench.py`` works from a checkout.
"""

from __future__ import annotations

import sys

from quadsim.commands.bench import main

if __name__ == "__main__":
    sys.exit(main())
