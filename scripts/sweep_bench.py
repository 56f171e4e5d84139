"""Benchmark of a design study's scaling: a 200-variant Latin hypercube on 2 workers vs 1.

A thin wrapper of :mod:`quadsim.sweep.bench`, kept so ``python scripts/sweep_bench.py``
works from a checkout.
"""

from __future__ import annotations

import sys

from quadsim.sweep.bench import main

if __name__ == "__main__":
    sys.exit(main())
