"""Choose a motor and reducer per joint from a run's (or a sweep's) joint loads.

A thin wrapper of ``quadsim sizing`` (:mod:`quadsim.commands.sizing`), kept so
``python scripts/size_drives.py`` works from a checkout.
"""

from __future__ import annotations

import sys

from quadsim.commands.sizing import main

if __name__ == "__main__":
    sys.exit(main())
