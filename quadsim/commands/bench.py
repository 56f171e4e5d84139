"""Benchmark: the closed loop and the logs against raw MuJoCo stepping, memory, sweep speed-up.

Prints its figures from one run on this machine, with PASS or FAIL beside each target.
Rounds alternate (pipeline with both logs, without logs, raw stepping) and medians of the
per-round ratios are quoted. A round's cost per simulated second is the time after setup
(stepping, control, checks, logs, summary, closing the files) over the simulated time; raw
stepping is MuJoCo's rollout of the same scene through the controls the run applied, the
settling before t = 0 included. Rounds in which other processes took CPU are repeated,
and figures from a busy machine are flagged, not passed. Targets (issue #21): model mode with
both logs <= 2.0x raw stepping, without logs <= 1.5x; servo mode <= 1.3x; a 60 s trot under
400 MB; a sweep on two workers >= 1.6x one; the trot with the selected drives in the loop
(issue #20) <= 1.3x the same run with ideal motors, with and without logs.
    %(prog)s [--duration 10] [--rounds 5] [--mode both|model|servo] [--skip-memory]
        [--skip-sweep] [--skip-drives | --only-drives] [--qp] [--record-every 1] [--check]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import daqp
import mujoco
import numpy as np
from mujoco import rollout

from quadsim import gait as gait_mod
from quadsim import model as model_mod
from quadsim import runner, sim
from quadsim.cli import ArgumentParser, run_cli
from quadsim.control.model_controller import ModelController, stand_pose
from quadsim.params import REPO_ROOT, load_params
from quadsim.run import Control, Logs, Output, Prepared, RunSpec, prepare

_PEAK_PROBE = """
import runpy, sys
sys.argv = [sys.argv[1], *sys.argv[2:]]
try:
    runpy.run_path(sys.argv[0], run_name="__main__")
except SystemExit as exc:
    if exc.code:
        raise
import resource
status = open("/proc/self/status").read()
child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
print(int(status.split("VmHWM:")[1].split()[0]) / 1024, child)
"""
"""Runs a script and prints its own peak RSS (VmHWM) and its largest child's [MB] (a log
writer process where the run has one, quadsim.log_process; run_trot.py writes its logs on a
thread, and its largest child is a short-lived helper some library starts).
Read from this benchmark's own children instead, a run's peak would also count the
benchmark's pages the run process holds between fork and exec."""


def peak_memory() -> tuple[float, float]:
    """Peak resident memory of a 60 s default trot with its logs, in a process of its own.

    Returns:
      (the stepping process's peak, its largest child's peak) [MB].
    """
    with tempfile.TemporaryDirectory() as tmp:
        args = ["--duration", "60", "--out", str(Path(tmp) / "m"), "--quiet"]
        proc = subprocess.run(
            [sys.executable, "-c", _PEAK_PROBE, str(REPO_ROOT / "scripts" / "run_trot.py"), *args],
            check=True,
            capture_output=True,
            text=True,
            env={**os.environ, "RERUN_ANALYTICS": "off"},
        )
    parent, child = proc.stdout.strip().splitlines()[-1].split()
    return float(parent), float(child)


def main(argv: list[str] | None = None) -> int:
    """Run the command on ``argv`` (default: the process's arguments); the exit code."""
    parser = ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--duration", type=float, default=10.0, help="simulated s a run (10)")
    parser.add_argument("--rounds", type=int, default=5, help="alternating rounds (5)")
    parser.add_argument("--skip-memory", action="store_true")
    parser.add_argument("--skip-sweep", action="store_true")
    parser.add_argument(
        "--skip-drives", action="store_true", help="skip the drives-in-the-loop rounds"
    )
    parser.add_argument(
        "--only-drives",
        action="store_true",
        help="only the drives-in-the-loop rounds (no modes, memory or sweep)",
    )
    parser.add_argument("--qp", action="store_true", help="also time the stance-force QP solvers")
    parser.add_argument(
        "--record-every",
        type=int,
        default=1,
        help="log every k-th step in the modes' logged runs, not the drives' (1); targets "
        "are judged only at 1",
    )
    parser.add_argument(
        "--mode",
        choices=("both", "model", "servo"),
        default="both",
        help="control mode(s) to measure (both)",
    )
    parser.add_argument(
        "--check", action="store_true", help="exit 1 when a target fails or was not measured"
    )
    try:
        args = parser.parse_args(argv)
        if not 3.0 <= args.duration <= 600.0:
            parser.error(f"--duration {args.duration:g}: valid range [3, 600] s")
        if not 1 <= args.rounds <= 50:
            parser.error(f"--rounds {args.rounds}: valid range [1, 50]")
        if not 1 <= args.record_every <= 1000:
            parser.error(f"--record-every {args.record_every}: valid range [1, 1000]")
    except SystemExit as exc:  # the usage error is printed; nothing ran
        return int(exc.code or 0)
    return run_cli(lambda: bench(args))


def _verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


BUSY_CORES = 0.3
"""CPU that other processes may take during a measurement before it counts as disturbed
[cores]."""
RETRIES = 2
"""Extra attempts at a disturbed round before its figure is flagged [-]."""


def _busy_jiffies() -> tuple[int, int]:
    """(non-idle, all) CPU time of the whole machine since boot [clock ticks]."""
    fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)  # idle + iowait
    return sum(fields) - idle, sum(fields)


def _own_cpu() -> float:
    """CPU time of this process and its finished children [s]."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


class Disturbance:
    """CPU taken by other processes while a block runs, in cores (``others``)."""

    def __enter__(self) -> Disturbance:
        self.others = 0.0
        if not Path("/proc/stat").exists():
            return self
        self._busy, self._own, self._t = _busy_jiffies()[0], _own_cpu(), time.perf_counter()
        return self

    def __exit__(self, *exc: object) -> None:
        if not Path("/proc/stat").exists():
            return
        wall = time.perf_counter() - self._t
        busy = (_busy_jiffies()[0] - self._busy) / os.sysconf("SC_CLK_TCK")
        self.others = max(0.0, busy - (_own_cpu() - self._own)) / max(wall, 1e-9)


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min) on {os.cpu_count()} cores"


def raw_stepping(model: mujoco.MjModel, qpos0: np.ndarray, ctrl: np.ndarray) -> float:
    """Wall time of stepping ``model`` from ``qpos0`` through ``ctrl`` in rollout [s].

    Nothing but the state and the sensors is recorded: the least a run could do.
    """
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    data.qpos[:] = qpos0
    mujoco.mj_forward(model, data)
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, full))
    mujoco.mj_getState(model, data, state, full)
    out_state = np.empty((1, ctrl.shape[0], state.size))
    out_sensor = np.empty((1, ctrl.shape[0], model.nsensordata))
    t = time.perf_counter()
    rollout.rollout(model, data, state, ctrl[None], state=out_state, sensordata=out_sensor)
    return time.perf_counter() - t


def _applied_controls(prep: Prepared, record: runner.sim.Record) -> np.ndarray:
    """The actuator controls of a run, step by step, the settling first (its first row)."""
    model = prep.model
    settle = int(round(float(record.meta.get("settle_s", 0.0)) / model.opt.timestep))
    if prep.mode == "servo":
        ctrl = sim.servo_controls(model, record.q_ref, record.qd_ref)
    else:
        ctrl = record.torque
    return np.concatenate([np.repeat(ctrl[:1], settle, axis=0), ctrl])


def _cost(result: runner.RunResult) -> float:
    """Wall time of a run after its setup [s]."""
    w = result.wall_s
    return w["simulate"] + w["summary"] + w["log_close"]


def measure(mode: str, args: argparse.Namespace) -> dict:
    """Alternating rounds of the default trot in one control mode (see the module doc)."""
    spec = RunSpec(gait="trot", duration=args.duration, control=Control(mode=mode))
    prep = prepare(spec)

    def pipeline(logs: bool) -> runner.RunResult:
        # The run without logs stays at every step: raw stepping replays its record.
        every = args.record_every if logs else 1
        with tempfile.TemporaryDirectory() as tmp:
            run = dataclasses.replace(
                spec,
                logs=Logs(mcap=logs, rerun=logs, progress=False, record_every=every),
                output=Output(folder=Path(tmp) / "run"),
            )
            result = runner.run(run)
            result.paths = {k: p.stat().st_size for k, p in result.paths.items()}
            return result

    pipeline(False)  # compile and warm every cache once, outside the figures
    qpos0 = stand_pose(prep.model, prep.gait, prep.robot.foot_radius)
    rounds: list[dict] = []
    disturbed = []
    for _ in range(args.rounds):
        for _attempt in range(1 + RETRIES):
            with Disturbance() as dist:
                logged, bare = pipeline(True), pipeline(False)
                raw = raw_stepping(prep.model, qpos0, _applied_controls(prep, bare.record))
            if dist.others <= BUSY_CORES:
                break
        disturbed.append(dist.others)
        rounds.append(
            {
                "raw": raw,
                "logged": _cost(logged),
                "bare": _cost(bare),
                "cpu_logged": logged.cpu_s,
                "cpu_bare": bare.cpu_s,
                "walls": logged.wall_s,
                "sizes": logged.paths,
                "others": dist.others,
            }
        )
    return {"rounds": rounds, "busy": max(disturbed) > BUSY_CORES, "others": max(disturbed)}


def measure_drives(args: argparse.Namespace) -> dict:
    """Alternating rounds: the trot with ideal motors and with the selected drives in the loop.

    The ideal run carries the selection's rotors (models/rotors_mission.toml), so both runs
    have the same dynamics and differ only by the motor model and its logs.
    """
    cases = {
        "ideal": RunSpec(gait="trot", duration=args.duration, params=ROTORS),
        "drives": RunSpec(gait="trot", duration=args.duration, drives="selected"),
    }

    def pipeline(spec: RunSpec, logs: bool) -> float:
        with tempfile.TemporaryDirectory() as tmp:
            run = dataclasses.replace(
                spec,
                logs=Logs(mcap=logs, rerun=logs, progress=False),
                output=Output(folder=Path(tmp) / "run"),
            )
            return _cost(runner.run(run))

    for spec in cases.values():
        pipeline(spec, False)  # warm the caches
    rounds, disturbed = [], []
    for _ in range(args.rounds):
        for _attempt in range(1 + RETRIES):
            with Disturbance() as dist:
                r = {
                    f"{name}_{'logged' if logs else 'bare'}": pipeline(spec, logs)
                    for logs in (True, False)
                    for name, spec in cases.items()
                }
            if dist.others <= BUSY_CORES:
                break
        disturbed.append(dist.others)
        rounds.append(r)
    return {"rounds": rounds, "busy": max(disturbed) > BUSY_CORES, "others": max(disturbed)}


def report_drives(m: dict, args: argparse.Namespace) -> list[bool]:
    """Print the drives-in-the-loop cost and its verdicts (issue #20: <= 1.3x ideal)."""
    ok = []
    for key, label in (("logged", "with both logs"), ("bare", "without logs")):
        ratios = [r[f"drives_{key}"] / r[f"ideal_{key}"] for r in m["rounds"]]
        ratio = float(np.median(ratios))
        rtf = args.duration / float(np.median([r[f"drives_{key}"] for r in m["rounds"]]))
        passed = ratio <= DRIVES_TARGET and not m["busy"]
        verdict = "BUSY" if m["busy"] else _verdict(passed)
        print(
            f"drives in the loop, {label}: {ratio:.2f}x the same run with ideal motors (median "
            f"of {_listing(ratios)}), real-time factor {rtf:.1f}x; target <= "
            f"{DRIVES_TARGET:g}x {verdict}"
        )
        ok.append(passed)
    return ok


ROTORS = model_mod.MODELS_DIR / "rotors_mission.toml"
"""The selected drives' rotors as Table-1 parameters: the ideal run of the drives figure."""
DRIVES_TARGET = 1.3
"""Cost of a run with drives in the loop over the same run with ideal motors (issue #20) [-]."""

TARGETS = {
    "model": {"logged": 2.0, "bare": 1.5},  # issue #21
    "servo": {"logged": 1.3},  # issues #6 and #10
}
"""Cost per simulated second over raw stepping that each control mode must meet [-]."""
SWEEP_TARGET = 1.6
"""Speed-up of a sweep on two worker processes over one (issue #6) [-]."""
MEMORY_TARGET_MB = 400.0
"""Peak resident memory of a 60 s default trot with its logs (issue #6) [MB]."""


def _listing(values: list[float], fmt: str = ".2f") -> str:
    return ", ".join(format(v, fmt) for v in values)


def report(mode: str, m: dict, args: argparse.Namespace) -> list[bool]:
    """Print one mode's figures and its verdicts; whether each target passed."""
    rounds, d = m["rounds"], args.duration
    raw = [r["raw"] / d * 1e3 for r in rounds]
    print(
        f"{mode}: raw stepping: {float(np.median(raw)):.1f} ms per simulated second (median of "
        f"{len(rounds)}: {_listing(raw, '.1f')}); MuJoCo's rollout of the run's own controls"
    )
    w = {k: float(np.median([r["walls"][k] for r in rounds])) for k in rounds[0]["walls"]}
    every = args.record_every
    kept = "every step" if every == 1 else f"once every {every} steps; no target judged"
    print(f"{mode}: a {d:g} s trot with MCAP + Rerun ({kept}), median wall times by stage:")
    print(f"  setup                {w['setup']:7.3f} s (model, checks, output folder; not counted)")
    print(f"  simulate             {w['simulate']:7.3f} s (settling, stepping, control, checks)")
    print(f"  summary              {w['summary']:7.3f} s (envelope + summary.json)")
    print(f"  close the logs       {w['log_close']:7.3f} s (the writer's last chunks, renames)")
    print(
        f"    writing, in the writer: MCAP {w.get('mcap_busy', 0.0):.3f} s, Rerun "
        f"{w.get('rrd_busy', 0.0):.3f} s"
    )
    for kind, size in rounds[-1]["sizes"].items():
        print(f"  file {kind}: {size / 1e6:.2f} MB")
    print(f"  other processes' CPU in each round: {_listing([r['others'] for r in rounds])} cores")
    ok = []
    for key, label in (("logged", "with both logs"), ("bare", "without logs")):
        ratios = [r[key] / r["raw"] for r in rounds]
        ratio = float(np.median(ratios))
        rtf = d / float(np.median([r[key] for r in rounds]))
        line = (
            f"{mode}: {label}: {ratio:.2f}x raw stepping per simulated second (median of "
            f"{_listing(ratios)}), real-time factor {rtf:.1f}x"
        )
        # The targets are set for the default logs, every step.
        target = TARGETS[mode].get(key) if every == 1 else None
        if target is None:
            print(line)
            continue
        passed = ratio <= target and not m["busy"]
        verdict = "BUSY" if m["busy"] else _verdict(passed)
        print(f"{line}; target <= {target:g}x {verdict}")
        ok.append(passed)
    # The floor the cores set: a run cannot take less wall time than its CPU time spread
    # over every core, whatever overlaps (docs/performance.md, the servo target).
    # The cores this process may run on (affinity, a container's limit), not the host's.
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    cores = cores or 1
    for key, label in (("logged", "with both logs"), ("bare", "without logs")):
        cpu = [r[f"cpu_{key}"] for r in rounds]
        floor = [c / cores / r["raw"] for c, r in zip(cpu, rounds, strict=True)]
        print(
            f"{mode}: {label}: CPU time {float(np.median(cpu)):.2f} s (median of "
            f"{_listing(cpu)}; this process, every thread); on {cores} cores no less than "
            f"{float(np.median(floor)):.2f}x raw stepping"
        )
    if m["busy"]:
        print(
            f"{mode}: other processes took up to {m['others']:.2f} cores during the rounds "
            f"({_load()}): the figures are not reliable; rerun on a quiet machine"
        )
    return ok


def qp_solvers(ticks: int = 2000) -> None:
    """DAQP against quadprog on the stance-force QPs of a steady model-controlled trot.

    quadprog (``pip install quadprog``) is not a dependency; without it only DAQP is timed.
    """
    gait = gait_mod.load_gait("trot")
    scene = model_mod.load_scene(actuation="torque")
    data = mujoco.MjData(scene)
    data.qpos[:] = stand_pose(scene, gait, load_params().leg.foot_radius)
    mujoco.mj_forward(scene, data)
    ctrl = ModelController(gait)
    ctrl.reset(scene, data)
    problems = []
    for k in range(ticks):
        mujoco.mj_step1(scene, data)
        data.ctrl[:] = ctrl.compute(k * 0.002, data)
        mujoco.mj_step2(scene, data)
        for _ in range(3):
            mujoco.mj_step(scene, data)
        qp = ctrl.qp
        if k * 0.002 > gait.start_time + 1.0 and k % 5 == 0:
            problems.append(
                (
                    qp.h.copy(),
                    qp.g.copy(),
                    qp.upper.copy(),
                    qp.lower.copy(),
                    qp.sense.copy(),
                    qp.f.copy(),
                )
            )
    cons = ctrl.qp.constraints
    t = time.perf_counter()
    for h, g, up, lo, sense, _ in problems:
        daqp.solve(h, g, cons, up, lo, sense)
    t_daqp = (time.perf_counter() - t) / len(problems)
    line = f"stance-force QP ({len(problems)} of a trot): DAQP {t_daqp * 1e6:.1f} us a solve"
    try:
        import quadprog
    except ImportError:
        print(line + "; quadprog not installed (pip install quadprog to compare)")
        return
    solved, worst, t = 0, 0.0, time.perf_counter()
    for h, g, up, lo, sense, f in problems:
        # quadprog: min x'Gx/2 - a'x subject to C'x >= b, the first meq rows equalities.
        eq = [np.eye(12)[k] for k in range(12) if sense[k] == 5]
        rows, b = list(eq), [0.0] * len(eq)
        for r in range(cons.shape[0]):
            if up[12 + r] < 1e29:
                rows.append(-cons[r])
                b.append(-up[12 + r])
            if lo[12 + r] > -1e29 and lo[12 + r] != up[12 + r]:
                rows.append(cons[r])
                b.append(lo[12 + r])
        try:
            x = quadprog.solve_qp(h, -g, np.array(rows).T, np.array(b), len(eq))[0]
        except ValueError:  # its dual method rejects the degenerate ramp bounds
            continue
        solved += 1
        worst = max(worst, float(np.abs(x - f).max()))
    t_qp = (time.perf_counter() - t) / len(problems)
    print(
        f"{line}; quadprog {t_qp * 1e6:.1f} us (solved {solved} of {len(problems)}, "
        f"largest difference {worst:.1e} N)"
    )


def bench(args: argparse.Namespace) -> int:
    """The benchmark itself (figures printed as they are measured); the exit code."""
    model = model_mod.load_scene()
    print(f"model: {model.nq} qpos, {model.nv} dof, timestep {model.opt.timestep * 1e3:.2f} ms")
    print(f"machine: {_load()} before the benchmark")
    t = time.perf_counter()
    import rerun  # noqa: F401 - once per process; the log writers fork with it loaded

    print(f"import rerun-sdk: {time.perf_counter() - t:.3f} s (once per process, not counted)")
    if args.qp:
        qp_solvers()
    modes = ("model", "servo") if args.mode == "both" else (args.mode,)
    if args.only_drives:
        modes, args.skip_memory, args.skip_sweep, args.skip_drives = (), True, True, False
    passed: list[bool] = []
    for mode in modes:
        passed += report(mode, measure(mode, args), args)

    if not args.skip_drives:
        passed += report_drives(measure_drives(args), args)

    if not args.skip_memory:
        parent, child = peak_memory()
        total = parent + child
        print(
            f"peak resident memory, 60 s trot (run_trot.py in a new process): {parent:.0f} MB "
            f"stepping + {child:.0f} MB its largest child = {total:.0f} MB (a child's pages "
            f"shared with the stepping process counted twice); target < {MEMORY_TARGET_MB:.0f} MB "
            f"{_verdict(total < MEMORY_TARGET_MB)}"
        )
        passed.append(total < MEMORY_TARGET_MB)

    if not args.skip_sweep:
        passed.append(sweep_speedup())
    print(f"targets: {sum(passed)} of {len(passed)} passed")
    return 1 if args.check and not all(passed) else 0


def sweep_speedup() -> bool:
    """Time a sweep on one and on two workers, three pairs; whether the target passed."""
    from quadsim.sweep import Axis, SweepSpec, run_sweep

    spec = SweepSpec(axes=(Axis("speed", 0.3, 0.5, 8),), duration=8.0)
    ratios, others = [], []
    for _ in range(3):
        for _attempt in range(1 + RETRIES):
            with Disturbance() as dist:
                t = time.perf_counter()
                run_sweep(spec, workers=1, progress=False)
                one = time.perf_counter() - t
                t = time.perf_counter()
                run_sweep(spec, workers=2, progress=False)
                two = time.perf_counter() - t
            if dist.others <= BUSY_CORES:
                break
        ratios.append(one / two)
        others.append(dist.others)
        print(
            f"sweep of 8 variants x 8 s: 1 worker {one:.2f} s, 2 workers {two:.2f} s, "
            f"speed-up {one / two:.2f}x (other processes: {dist.others:.2f} cores)"
        )
    median = float(np.median(ratios))
    busy = max(others) > BUSY_CORES
    if busy:
        print(
            f"sweep speed-up on {os.cpu_count()} cores: not measured, other processes took up "
            f"to {max(others):.2f} cores ({_load()}); target >= {SWEEP_TARGET:g}x BUSY"
        )
        return False
    print(
        f"sweep speed-up on {os.cpu_count()} cores: median {median:.2f}x (min "
        f"{min(ratios):.2f}, max {max(ratios):.2f}); target >= {SWEEP_TARGET:g}x "
        f"{_verdict(median >= SWEEP_TARGET)}"
    )
    return median >= SWEEP_TARGET
