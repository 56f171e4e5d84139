"""A test backend whose infrastructure 'loses' chosen variants (shared by the sweep tests)."""

from __future__ import annotations

from quadsim.sweep import LocalBackend, Lost


class Flaky(LocalBackend):
    """One process; the infrastructure 'loses' the given ids, and every started id is noted."""

    def __init__(self, lose=()):
        super().__init__(1)
        self.lose, self.started = set(lose), []

    def map_unordered(self, fn, jobs):
        for key, args in jobs:
            self.started.append(key)
            yield key, Lost("connection to the scheduler closed") if key in self.lose else fn(*args)
