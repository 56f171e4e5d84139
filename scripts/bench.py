"""Benchmark: raw MuJoCo stepping vs the whole pipeline, memory, file sizes, sweep speed-up.

Prints its figures from one run on this machine; the last line holds the pipeline / raw
stepping ratio. Targets (issue #6): ratio <= 1.3, logging <= 15% of the total, a 60 s trot
under 400 MB peak memory, parallel sweep >= 1.6x one worker.
    python scripts/bench.py [--duration 20] [--skip-memory] [--skip-sweep]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout

from quadsim import gait as gait_mod
from quadsim import model as model_mod
from quadsim import runner, sim
from quadsim.cli import ArgumentParser, run_cli
from quadsim.params import REPO_ROOT


def raw_stepping(model: mujoco.MjModel, ctrl: np.ndarray) -> float:
    """Wall time of stepping the scene through ``ctrl`` in rollout, nothing recorded [s]."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, full))
    mujoco.mj_getState(model, data, state, full)
    out_state = np.empty((1, ctrl.shape[0], state.size))
    out_sensor = np.empty((1, ctrl.shape[0], model.nsensordata))
    t = time.perf_counter()
    rollout.rollout(model, data, state, ctrl[None], state=out_state, sensordata=out_sensor)
    return time.perf_counter() - t


_PEAK_PROBE = """
import runpy, sys
sys.argv = [sys.argv[1], *sys.argv[2:]]
try:
    runpy.run_path(sys.argv[0], run_name="__main__")
except SystemExit as exc:
    if exc.code:
        raise
status = open("/proc/self/status").read()
print(int(status.split("VmHWM:")[1].split()[0]) / 1024)
"""
"""Runs a script and prints its own peak RSS (VmHWM) [MB]. The kernel's maximum RSS of a child
(getrusage) also counts the parent's pages the child holds between fork and exec: read that
way at the end of this benchmark, a 60 s run peaked at 413 MB while on its own it peaks at
about 310 MB."""


def peak_memory() -> float:
    """Peak resident memory of a 60 s default trot with its logs, in a process of its own [MB]."""
    with tempfile.TemporaryDirectory() as tmp:
        args = ["--duration", "60", "--out", str(Path(tmp) / "m"), "--quiet"]
        proc = subprocess.run(
            [sys.executable, "-c", _PEAK_PROBE, str(REPO_ROOT / "scripts" / "run_trot.py"), *args],
            check=True,
            capture_output=True,
            text=True,
            env={**os.environ, "RERUN_ANALYTICS": "off"},
        )
    return float(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--skip-memory", action="store_true")
    parser.add_argument("--skip-sweep", action="store_true")
    parser.add_argument(
        "--pairs", type=int, default=3, help="runs with and without logs (default 3)"
    )
    try:
        args = parser.parse_args(argv)
        if not 3.0 <= args.duration <= 600.0:
            parser.error(f"--duration {args.duration:g}: valid range [3, 600] s")
        if args.pairs < 1:
            parser.error(f"--pairs {args.pairs}: valid range >= 1")
    except SystemExit as exc:  # the usage error is printed; nothing ran
        return int(exc.code or 0)
    return run_cli(lambda: bench(args))


def bench(args: argparse.Namespace) -> int:
    """The benchmark itself (figures printed as they are measured)."""
    model = model_mod.load_scene()
    gait = gait_mod.load_gait("trot")
    dt = model.opt.timestep
    n = int(round(args.duration / dt))
    t = time.perf_counter()
    sp = gait_mod.setpoints(gait, sim.leg_geometries(model), np.arange(n) * dt)
    t_gait = time.perf_counter() - t
    ctrl = sim.servo_controls(model, sp.q, np.clip(sp.qd, -30, 30))
    print(f"model: {model.nq} qpos, {model.nv} dof, timestep {dt * 1e3:.2f} ms")

    t = time.perf_counter()
    import rerun  # noqa: F401 - a once-per-process cost, not one of the run's stages

    print(f"import rerun-sdk: {time.perf_counter() - t:.3f} s (once per process, not counted)")
    # Paired runs, alternating with and without the logs: the machine is shared, so medians
    # are quoted, the logging share is what the logs add, and ratios are taken pair by pair.
    # The half-length runs give the cost per simulated second, without the fixed costs.
    half = args.duration / 2

    def pipeline(duration: float, logs: bool) -> tuple[float, runner.RunResult]:
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            result = runner.run(
                gait,
                duration,
                Path(tmp) / "run",
                progress=False,
                write_mcap=logs,
                write_rerun=logs,
            )
            wall = time.perf_counter() - t
            result.paths = {k: p.stat().st_size for k, p in result.paths.items()}
            return wall, result

    raws, full, bare, walls, marginal = [], [], [], [], []
    for _ in range(args.pairs):
        raws.append(raw_stepping(model, ctrl))
        wall, result = pipeline(args.duration, True)
        full.append(wall)
        walls.append(result.wall_s)
        sizes = result.paths
        bare.append(pipeline(args.duration, False)[0])
        raw_half = raw_stepping(model, ctrl[: n // 2])
        marginal.append((wall - pipeline(half, True)[0]) / (raws[-1] - raw_half))
    raw, total, nolog = (float(np.median(x)) for x in (raws, full, bare))
    ratio = float(np.median(np.divide(full, raws)))
    print(
        f"raw stepping: {n} steps in {raw:.3f} s = {n / raw:,.0f} steps/s "
        f"({raw / args.duration * 1e3:.1f} ms per simulated second; median of "
        f"{', '.join(f'{x:.3f}' for x in raws)})"
    )
    w = {k: float(np.median([x[k] for x in walls])) for k in walls[0]}
    added = total - nolog
    print(
        f"pipeline, {args.duration:g} s trot with MCAP + Rerun + summary: {total:.3f} s "
        f"(median of {args.pairs}: {', '.join(f'{x:.3f}' for x in full)})"
    )
    print(f"  setup                {w['setup']:7.3f} s (model, checks, output folder, writers)")
    print(
        f"  simulate             {w['simulate']:7.3f} s (setpoints, rollout, checks, and "
        "the logs of each chunk while the next ones step)"
    )
    print(f"    of which gait generation {t_gait:.3f} s (setpoints of the whole run, alone)")
    print(f"  summary              {w['summary']:7.3f} s (envelope + summary.json)")
    print(f"  close the logs       {w['log_close']:7.3f} s (MCAP summary, .rrd footer, renames)")
    print(
        f"    of which writing the logs: MCAP {w['mcap_busy']:.3f} s, "
        f"Rerun {w['rrd_busy']:.3f} s (beside the stepping thread)"
    )
    print(
        f"same run without MCAP and Rerun: {nolog:.3f} s (median of "
        f"{', '.join(f'{x:.3f}' for x in bare)})"
    )
    print(f"logging adds {added:.3f} s = {100 * added / total:.1f}% of the total")
    print(f"real-time factor: {args.duration / total:.1f}x")
    print(
        f"per simulated second ({half:g} s runs against {args.duration:g} s, fixed costs "
        f"removed): pipeline / raw stepping {np.median(marginal):.2f} (median of "
        f"{', '.join(f'{x:.2f}' for x in marginal)})"
    )
    for kind, size in sizes.items():
        print(f"file {kind}: {size / 1e6:.2f} MB")

    if not args.skip_memory:
        peak = peak_memory()
        print(f"peak resident memory, 60 s trot (run_trot.py in a new process): {peak:.0f} MB")

    if not args.skip_sweep:
        from quadsim.sweep import Axis, SweepSpec, run_sweep

        spec = SweepSpec(axes=(Axis("speed", 0.3, 0.5, 8),), duration=8.0)
        ratios = []
        for _ in range(3):  # the machine is shared: pair the runs and quote the median
            t = time.perf_counter()
            run_sweep(spec, workers=1, progress=False)
            one = time.perf_counter() - t
            t = time.perf_counter()
            run_sweep(spec, workers=2, progress=False)
            two = time.perf_counter() - t
            ratios.append(one / two)
            print(
                f"sweep of 8 variants x 8 s: 1 worker {one:.2f} s, 2 workers {two:.2f} s, "
                f"speed-up {one / two:.2f}x"
            )
        print(
            f"sweep speed-up on {os.cpu_count()} cores: median {np.median(ratios):.2f}x "
            f"(min {min(ratios):.2f}, max {max(ratios):.2f})"
        )

    print(f"pipeline/raw ratio: {ratio:.2f} (median of the paired ratios)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
