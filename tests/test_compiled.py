"""The compiled closed loop (quadsim.control.compiled) against the Python loop it replaces."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import daqp
import mujoco
import numpy as np
import pytest

from quadsim.control import compiled, kernels, loop
from quadsim.control.model_controller import ModelController
from quadsim.run import RunSpec, prepare, simulate
from quadsim.sim import ARRAY_FIELDS, DRIVE_FIELDS, SensorLayout


def _both(spec: RunSpec, monkeypatch: pytest.MonkeyPatch):
    """The same prepared run through the compiled loop and through the Python loop."""
    prep = prepare(spec)
    fast = simulate(prep)
    with monkeypatch.context() as m:
        m.setattr(compiled, "supports", lambda controller: False)
        slow = simulate(prep)
    return fast, slow


@pytest.mark.parametrize(
    "spec",
    [
        RunSpec(gait="trot", duration=2.0),
        # The body sway (kernels.sway); a gait with a flight phase; a mission's references.
        RunSpec(gait="walk", duration=2.0),
        RunSpec(gait="bound", duration=2.0),
        RunSpec(mission=Path(__file__).parent / "data" / "mission_short.toml"),
        # Drives in the loop: the current clamp and the hot winding's R(T)/R compensation.
        RunSpec(gait="trot", duration=2.0, drives="tests/data/drives_thermal.toml", ambient=60),
        # A terrain: the ground followed, footholds off the stairs' edges, pyramids turned.
        RunSpec(gait="trot", duration=7.0, terrain="stairs"),
        RunSpec(gait="trot", duration=7.0, terrain="rough"),
    ],
    ids=["trot", "walk", "bound", "mission", "drives-hot", "stairs", "rough"],
)
def test_the_compiled_loop_records_what_the_python_loop_records(spec, monkeypatch) -> None:
    fast, slow = _both(spec, monkeypatch)
    assert len(fast) == len(slow) > 0
    for name in ARRAY_FIELDS + DRIVE_FIELDS:
        a, b = getattr(fast, name), getattr(slow, name)
        if a is None:
            assert b is None, name
            continue
        # Bit for bit (NaN where both have none): the same operations in the same order.
        np.testing.assert_array_equal(a, b, err_msg=name)
    assert fast.meta == slow.meta


def test_a_pushed_run_is_the_same_in_both_loops(monkeypatch) -> None:
    from quadsim import locomotion

    prep = prepare(RunSpec(gait="trot", duration=2.0))
    push = (1.0, np.array([0.0, 12.0, 0.0]))

    def run():
        return locomotion.run_gait(prep.model, prep.gait, 2.0, prep.robot, push=push)

    fast = run()
    with monkeypatch.context() as m:
        m.setattr(compiled, "supports", lambda controller: False)
        slow = run()
    np.testing.assert_array_equal(fast.torque, slow.torque)
    np.testing.assert_array_equal(fast.trunk_linvel, slow.trunk_linvel)
    # The push moved the trunk sideways: it was applied, in both.
    vy = fast.trunk_linvel[:, 1]
    assert np.abs(vy[fast.time > 1.0]).max() > 5 * np.abs(vy[fast.time < 1.0]).max()


def test_the_c_call_of_daqp_solves_as_its_python_wrapper_on_a_runs_qps() -> None:
    """QPCall's structs against daqp.solve, on the stance QPs of a trot (bit for bit)."""
    prep = prepare(RunSpec(gait="trot", duration=1.0))
    model = prep.model
    ctl = ModelController(prep.gait)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    ctl.reset(model, data)
    call = compiled.QPCall(ctl.qp)
    act = SensorLayout.of(model).actuator
    solved = 0
    for k in range(1500):
        if k % 4 == 0:
            mujoco.mj_step1(model, data)
            data.ctrl[act] = ctl.compute((k - 1000) * model.opt.timestep, data)
            qp = ctl.qp
            x, _, flag, _ = daqp.solve(qp.h, qp.g, qp.constraints, qp.upper, qp.lower, qp.sense)
            problem, result = call.addresses
            compiled.DAQP_QUADPROG(result, problem, None)
            assert call.result_i32[kernels.QP_EXITFLAG] == flag
            np.testing.assert_array_equal(call.x, x)
            solved += flag == 1
            mujoco.mj_step2(model, data)
        else:
            mujoco.mj_step(model, data)
    assert solved > 300


def test_an_error_of_the_chunks_consumer_stops_the_run(monkeypatch) -> None:
    """on_chunk runs on a thread beside the compiled loop; its error still ends the run."""
    prep = prepare(RunSpec(gait="trot", duration=4.0))
    seen: list[float] = []

    def consumer(chunk):
        seen.append(float(chunk.time[0]))
        if len(seen) == 2:
            raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        simulate(prep, on_chunk=consumer)
    # In order, and the run stopped within a chunk of the failing one.
    assert seen[:2] == [0.0, 1.0] and len(seen) <= 3


def test_every_chunk_reaches_the_consumer_before_the_run_returns() -> None:
    prep = prepare(RunSpec(gait="trot", duration=3.0))
    seen = []
    rec = simulate(prep, on_chunk=lambda chunk: seen.append(len(chunk)))
    assert sum(seen) == len(rec) and len(seen) == 3


def test_no_chunk_reaches_the_consumer_after_its_error() -> None:
    """A failed write is the last: the logs have no gap after it, and it is raised once."""
    for _ in range(20):
        seen: list[int] = []

        def consumer(chunk: int, seen: list[int] = seen) -> None:
            seen.append(chunk)
            if chunk == 1:
                raise OSError("disk full")

        handoff = loop._Handoff(consumer)
        raised = 0
        for i in range(6):
            try:
                handoff(i)
            except OSError:
                raised += 1
        try:
            handoff.close(raise_error=raised == 0)
        except OSError:
            raised += 1
        assert seen == [0, 1] and raised == 1


def test_the_consumers_error_is_raised_inside_a_callers_except_block() -> None:
    def consumer(chunk: int) -> None:
        raise OSError("disk full")

    try:
        raise KeyError("the caller's own, handled")
    except KeyError:
        handoff = loop._Handoff(consumer)
        handoff(0)
        with pytest.raises(OSError, match="disk full"):
            handoff.close()


def test_the_switch_interval_is_restored_unless_changed_meanwhile() -> None:
    before = sys.getswitchinterval()
    try:
        handoff = loop._Handoff(lambda chunk: None)
        assert sys.getswitchinterval() <= 5e-4
        handoff.close()
        assert sys.getswitchinterval() == before
        handoff = loop._Handoff(lambda chunk: None)
        sys.setswitchinterval(0.002)  # someone else's choice, kept
        handoff.close()
        assert sys.getswitchinterval() == 0.002
    finally:
        sys.setswitchinterval(before)


def test_mujoco_refusing_the_model_raises_before_the_compiled_loop() -> None:
    """A configuration error is raised through the bindings, as the Python loop raises it."""
    prep = prepare(RunSpec(gait="trot", duration=1.0))
    model = dataclasses.replace(prep).model
    model.opt.integrator = 99
    with pytest.raises(mujoco.FatalError, match="invalid integrator"):
        simulate(prep)


_FATAL_MID_RUN = """
import sys
from quadsim.control import compiled
advance = compiled.CompiledLoop.advance
def broken(self, start, stop, **kw):
    if start > 0:  # after the checks and the settling: MuJoCo's mju_error at the next step
        self.model.opt.integrator = 99
    return advance(self, start, stop, **kw)
compiled.CompiledLoop.advance = broken
from quadsim.commands import main
sys.exit(main(["run", "--duration", "3", "--out", sys.argv[1], "--quiet"]))
"""


def test_a_fatal_error_inside_the_compiled_loop_says_where_and_leaves_no_complete_file(
    tmp_path: Path,
) -> None:
    out = tmp_path / "run"
    done = subprocess.run(
        [sys.executable, "-c", _FATAL_MID_RUN, str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert done.returncode == 1, done.stderr
    # The step that failed: the first held step of the second chunk's first tick.
    assert re.search(r"fatal error in the compiled loop at t = 1\.000\d s", done.stderr), (
        done.stderr
    )
    assert "invalid integrator" in done.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names and all(n.endswith(".partial") for n in names), names


def test_the_c_entry_points_are_the_loaded_libraries() -> None:
    """ctypes opened the very libmujoco the bindings use (one copy mapped in the process)."""
    maps = Path("/proc/self/maps")
    if not maps.exists():
        pytest.skip("no /proc/self/maps on this system")
    paths = {line.split()[-1] for line in maps.read_text().splitlines() if "libmujoco" in line}
    assert len(paths) == 1, paths


@pytest.mark.parametrize(
    ("rate", "duration", "every"),
    [(1000.0, 1.5, 1), (2000.0, 1.5, 1), (666.0, 1.5, 1), (500.0, 1.5013, 1), (500.0, 1.5, 3)],
    ids=["1 kHz", "every step", "666 Hz", "a partial last tick", "every 3rd step kept"],
)
def test_both_loops_agree_at_other_rates_durations_and_record_steps(
    rate: float, duration: float, every: int, monkeypatch
) -> None:
    from quadsim import locomotion

    prep = prepare(RunSpec(gait="trot", duration=2.0))
    gait = dataclasses.replace(
        prep.gait, control=dataclasses.replace(prep.gait.control, rate_hz=rate)
    )

    def run():
        return locomotion.run_gait(prep.model, gait, duration, prep.robot, record_every=every)

    fast = run()
    with monkeypatch.context() as m:
        m.setattr(compiled, "supports", lambda controller: False)
        slow = run()
    assert len(fast) == len(slow) == len(np.arange(round(duration / 5e-4))[::every])
    for name in ("torque", "q", "qd", "stance", "phase", "q_ref", "foot_force"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)
    assert fast.meta["control_rate_hz"] == slow.meta["control_rate_hz"]


def test_a_subclass_that_changes_the_tick_keeps_the_python_loop() -> None:
    """A user's ModelController with its own compute is run as written, not compiled."""
    from quadsim.control import loop

    calls = {"n": 0}

    class Counting(ModelController):
        def compute(self, t, data):
            calls["n"] += 1
            return super().compute(t, data)

    prep = prepare(RunSpec(gait="trot", duration=1.0))
    assert compiled.supports(ModelController(prep.gait))
    assert not compiled.supports(Counting(prep.gait))
    ctl = Counting(prep.gait)
    rec = loop.run(prep.model, ctl, prep.gait, 1.0)
    assert calls["n"] == 250 + 500 and len(rec) == 2000


def test_a_controller_with_its_own_qp_or_command_keeps_the_python_loop() -> None:
    """The compiled loop calls DAQP itself and reads a chunk's commands ahead."""
    from quadsim.control.balance import ForceQP
    from quadsim.control.command import SpeedCommand

    class OwnQP(ForceQP):
        pass

    class OwnCommand(SpeedCommand):
        pass

    prep = prepare(RunSpec(gait="trot", duration=1.0))
    ctl = ModelController(prep.gait)
    ctl.qp = OwnQP(0.5, ctl.config.force_min, ctl.config.force_max)
    assert not compiled.supports(ctl)
    ctl = ModelController(prep.gait, command=OwnCommand((0.0, 1.0), (0.0, 0.2)))
    assert not compiled.supports(ctl)
    assert compiled.supports(
        ModelController(prep.gait, command=SpeedCommand((0.0, 1.0), (0.0, 0.2)))
    )
