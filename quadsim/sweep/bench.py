"""Benchmark of a design study's scaling: 2 workers against 1 on the same Latin hypercube.

A 200-variant Latin hypercube over thigh length, calf length, payload and speed (the trot under
its model controller) runs once on one worker and once on two; the script prints both wall
times, the speed-up with PASS or FAIL against the target (>= 1.8x), and whether the two tables
are the same bit for bit. Each variant simulates ``--duration`` seconds, 3.5 s by default
instead of a sweep's 6 s: the shortest run with a whole steady gait cycle after the start-up
(0.8 s) and the three-cycle speed ramp, so every variant still has steady figures.

    python scripts/sweep_bench.py [--samples 200] [--duration 3.5] [--dask]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from quadsim.cli import ArgumentParser, run_cli
from quadsim.errors import ConfigError
from quadsim.sweep.backends import Backend, DaskBackend, LocalBackend
from quadsim.sweep.engine import run_sweep
from quadsim.sweep.spec import Axis, SweepSpec, variants
from quadsim.sweep.variant import make_study, run_variant

TARGET = 1.8
"""Speed-up of two workers over one on a 2-core machine (issue #15) [-]."""

BENCH_AXES = (
    Axis("leg.thigh_length", 0.17, 0.25),
    Axis("leg.calf_length", 0.17, 0.25),
    Axis("mass.payload", 4.0, 12.0),
    Axis("speed", 0.2, 0.6),
)
"""The benchmark's design space: thigh and calf [m], payload [kg], trot speed [m/s]."""


def bench_spec(samples: int, duration: float, seed: int = 0) -> SweepSpec:
    """The benchmark's study."""
    return SweepSpec(axes=BENCH_AXES, method="lhs", samples=samples, seed=seed, duration=duration)


def timed(sweep: SweepSpec, backend: Backend, out: Path) -> tuple[float, list[dict]]:
    """Wall time of the sweep on ``backend`` [s], and its rows (streamed into ``out``)."""
    t = time.perf_counter()
    rows = run_sweep(sweep, progress=False, out=out, overwrite=True, backend=backend)
    return time.perf_counter() - t, rows


def warm_up(sweep: SweepSpec, backend: Backend) -> None:
    """Run one variant before the clock starts, where the timed variants will run.

    The first variant of a process pays for the imports and for loading the controller's
    compiled kernels (numba); that is a cost per process, not per variant. Local worker
    processes are forked from this one and inherit its warm state; Dask workers are warmed
    each.
    """
    args = (0, variants(sweep)[0], make_study(sweep))
    run_variant(*args)
    if isinstance(backend, DaskBackend):
        backend.client.run(run_variant, *args)


def _load() -> str:
    """The machine's 1-minute load average: another job on a 2-core machine shows there."""
    return f"; load average {os.getloadavg()[0]:.2f}" if hasattr(os, "getloadavg") else ""


def _backend(n: int, dask: bool) -> Backend:
    return DaskBackend(f"local:{n}") if dask else LocalBackend(n)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark on ``argv``; the exit code (0 whatever the verdict)."""
    parser = ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--samples", type=int, default=200, help="variants (200)")
    parser.add_argument("--duration", type=float, default=3.5, help="per variant [s] (3.5)")
    parser.add_argument("--seed", type=int, default=0, help="Latin-hypercube seed (0)")
    parser.add_argument(
        "--dask", action="store_true", help="on Dask LocalClusters (local:1, local:2)"
    )
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)

    def job() -> int:
        if args.samples < 2:
            raise ConfigError(f"--samples = {args.samples}; valid: integer >= 2")
        sweep = bench_spec(args.samples, args.duration, args.seed)
        kind = "Dask LocalCluster" if args.dask else "local processes"
        print(
            f"{args.samples}-variant Latin hypercube (thigh, calf, payload, speed), "
            f"{args.duration:g} s each, on {kind}; {os.cpu_count()} cores"
        )
        with tempfile.TemporaryDirectory() as tmp:
            with _backend(1, args.dask) as be:
                warm_up(sweep, be)
                one, rows1 = timed(sweep, be, Path(tmp) / "one")
            print(f"1 worker:  {one:7.2f} s ({args.samples / one:.2f} variants/s){_load()}")
            with _backend(2, args.dask) as be:
                warm_up(sweep, be)
                two, rows2 = timed(sweep, be, Path(tmp) / "two")
            print(f"2 workers: {two:7.2f} s ({args.samples / two:.2f} variants/s){_load()}")
        same = json.dumps(rows1, sort_keys=True) == json.dumps(rows2, sort_keys=True)
        ok = sum(r["status"] == "ok" for r in rows1)
        walking = sum(bool(r["walks"]) for r in rows1)
        print(
            f"rows: {ok} ok ({walking} walking), {len(rows1) - ok} failed; tables identical: {same}"
        )
        speedup = one / two
        verdict = "PASS" if speedup >= TARGET else "FAIL"
        print(f"speed-up 2 workers / 1: {speedup:.2f}x; target >= {TARGET:g}x {verdict}")
        return 0

    return run_cli(job)
