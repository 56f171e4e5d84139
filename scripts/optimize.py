"""Optimise the robot's design with Optuna: the lightest drives (or lowest peak torque) that walk.

A thin wrapper of :mod:`quadsim.commands.optimize`, kept so ``python scripts/optimize.py``
works from a checkout.
"""

from __future__ import annotations

import sys

from quadsim.commands.optimize import main

if __name__ == "__main__":
    sys.exit(main())
