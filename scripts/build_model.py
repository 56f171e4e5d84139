"""Regenerate the generated model files from the parameters.

A thin wrapper of ``quadsim build-model`` (:mod:`quadsim.commands.build_model`), kept so
``python scripts/build_model.py`` works from a checkout.
"""

from __future__ import annotations

import sys

from quadsim.commands.build_model import main

if __name__ == "__main__":
    sys.exit(main())
