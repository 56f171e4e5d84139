"""The closed loop in machine code: MuJoCo's steps and the model controller's ticks together.

The Python loop of :func:`quadsim.control.loop.run` pays for every tick a dozen Python calls
(``mj_step1``, the controller's three kernels, DAQP's wrapper, ``mj_step2``, the held steps,
the copies into the record): about 75 us a tick under cProfile against MuJoCo's 50 us of
stepping at 500 Hz (issue #21, docs/performance.md). Here one compiled call
(``kernels.run_ticks``, which :class:`CompiledLoop` drives) runs a whole chunk: MuJoCo's
``mj_step1`` / ``mj_step2`` / ``mj_step`` and DAQP's ``daqp_quadprog`` are called through
their C entry points (ctypes function pointers, called from Numba without the interpreter),
the tick's kernels are the
very :mod:`quadsim.control.kernels` the Python tick calls, and the sensors are copied into
the record's buffers. Python is entered only where the controller needs it: a leg lifting
off (its swing plan: path, inverse kinematics, eq. 9 tables) returns to Python, which plans
and resumes the tick.

The arithmetic is the Python tick's, operation for operation, so the records are
bit-identical to it (tests/test_compiled.py); DAQP is called as its Python wrapper calls it
(default settings, the same problem), which the tests check on the QPs of a run.

A terrain's ground is read through its compiled formulas (``kernels.ground_height``,
``ground_normal``, ``safe_x``: ``Terrain``'s own, bit for bit); a foot touching down there
returns to Python too, to turn its friction pyramid onto the ground's normal. Another
controller keeps the Python loop.
"""

from __future__ import annotations

import ctypes
import os
import sys
import threading
from pathlib import Path

import daqp
import mujoco
import numpy as np

from quadsim.control.balance import (
    MAX_FAILURES,
    REGULARISATION,
    SMOOTHING,
    ForceQP,
    too_many_failures,
)
from quadsim.control.command import SpeedCommand
from quadsim.control.kernels import DIVERGED, LANDED, LIFT, QP_FAILED, run_ticks
from quadsim.control.model_controller import (
    FRICTION_SPEED,
    GROUND_FILTER,
    TOUCHDOWN_TOLERANCE,
    ModelController,
)
from quadsim.params import GRAVITY


def _c_function(lib: ctypes.CDLL, name: str, nargs: int) -> ctypes._CFuncPtr:
    fn = getattr(lib, name)
    fn.argtypes = [ctypes.c_void_p] * nargs
    fn.restype = None
    return fn


def _mujoco_library() -> ctypes.CDLL:
    """The libmujoco the bindings loaded (dlopen of the same file returns the same library)."""
    folder = Path(mujoco.__file__).parent
    paths = sorted(folder.glob("libmujoco.so*")) + sorted(folder.glob("libmujoco*.dylib"))
    if not paths:
        raise OSError(f"no libmujoco.so or .dylib beside {mujoco.__file__}")
    return ctypes.CDLL(str(paths[0]))


try:
    _MJ = _mujoco_library()
    MJ_STEP = _c_function(_MJ, "mj_step", 2)
    MJ_STEP1 = _c_function(_MJ, "mj_step1", 2)
    MJ_STEP2 = _c_function(_MJ, "mj_step2", 2)
    DAQP_QUADPROG = _c_function(ctypes.CDLL(daqp.__file__), "daqp_quadprog", 3)
    _MJU_USER_ERROR = ctypes.c_void_p.in_dll(_MJ, "mju_user_error")
    _MJ_ERROR: str | None = None
# in_dll raises ValueError for a missing symbol, CDLL OSError, a missing function AttributeError
except (OSError, AttributeError, ValueError) as exc:  # pragma: no cover - Linux, macOS wheels
    # Where the C entry points cannot be found (another platform's library names), every run
    # takes the Python loop: slower, the same numbers.
    _MJ_ERROR = str(exc)

# MuJoCo's fatal errors (mju_error) become mujoco.FatalError only inside the bindings' own
# calls; called from compiled code, MuJoCo's default handler would exit the process saying
# nothing of the run. The handler below cannot raise through compiled code either (MuJoCo
# expects it not to return), so it says where the run was and exits.
_ERROR_HANDLER = ctypes.CFUNCTYPE(None, ctypes.c_char_p)
_stepping = threading.local()


@_ERROR_HANDLER
def _fatal_error(message: bytes) -> None:  # pragma: no cover - runs in a child process
    data = getattr(_stepping, "data", None)
    where = f" at t = {data.time:.4f} s" if data is not None else ""
    sys.stderr.write(
        f"quadsim: MuJoCo stopped with a fatal error in the compiled loop{where}: "
        f"{message.decode(errors='replace')}\n"
        "quadsim: a fatal error cannot be raised through compiled code: the process exits "
        "(status 1) and the run's files keep their .partial names\n"
    )
    sys.stderr.flush()
    os._exit(1)


def _install_error_handler() -> None:
    """Point ``mju_user_error`` at :func:`_fatal_error`, unless someone set a handler."""
    if _MJU_USER_ERROR.value is None:
        _MJU_USER_ERROR.value = ctypes.cast(_fatal_error, ctypes.c_void_p).value


class QPCall:
    """DAQP's ``DAQPProblem`` and ``DAQPResult`` of the stance QP, as DAQP's wrapper fills them.

    The layouts are those of DAQP's include/types.h and include/api.h: the problem holds
    ``n, m, ms`` (int), then the pointers ``H, f, A, bupper, blower, sense, break_points``,
    then ``nh, problem_type`` (int); the result the pointers ``x, lam``, ``fval,
    soft_slack`` (double), then ``exitflag`` (int). The buffers are zeroed and larger than
    the structs, so fields a later release appends read as 0 (tests/test_compiled.py checks
    the solutions against ``daqp.solve`` on a run's QPs).
    """

    def __init__(self, qp: object) -> None:
        self.qp = qp
        n = qp.h.shape[0]
        m = qp.upper.shape[0]
        self.x = np.zeros(n)
        self.lam = np.zeros(m)
        self.problem = np.zeros(32, dtype=np.int64)
        self.result = np.zeros(32, dtype=np.int64)
        self.result_i32 = self.result.view(np.int32)
        self.result[0], self.result[1] = self.x.ctypes.data, self.lam.ctypes.data
        self.refresh()

    def refresh(self) -> None:
        """Point the problem at the QP's current arrays (``set_normals`` replaces one)."""
        qp = self.qp
        arrays = (qp.h, qp.g, qp.constraints, qp.upper, qp.lower, qp.sense)
        for a in arrays:
            if not a.flags.c_contiguous:  # pragma: no cover - ForceQP allocates them so
                raise ValueError("the stance QP's arrays must be C-contiguous")
        self._keep = arrays
        p = self.problem
        p[:] = 0
        p32 = p.view(np.int32)
        p32[0], p32[1] = qp.h.shape[0], qp.upper.shape[0]
        p32[2] = qp.upper.shape[0] - qp.constraints.shape[0]
        p[2:8] = [a.ctypes.data for a in arrays]

    @property
    def addresses(self) -> tuple[int, int]:
        """(problem, result) addresses for :func:`run_ticks`."""
        return self.problem.ctypes.data, self.result.ctypes.data


def _f64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def _i64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.int64)


_TICK_METHODS = (
    "compute", "_sway", "_follow_ground", "_ground_targets", "_footholds", "_on_ground",
)  # fmt: skip
"""The ModelController methods whose work :func:`run_ticks` does itself."""


def supports(controller: object) -> bool:
    """Whether ``controller`` can run compiled: the model controller, on any terrain.

    A subclass that overrides a method of the tick (:data:`_TICK_METHODS`), or a controller
    given its own stance QP or speed command (the loop solves DAQP's problem itself and reads
    a chunk's commands ahead), keeps the Python loop, so its own code runs.
    """
    return (
        _MJ_ERROR is None
        and isinstance(controller, ModelController)
        and all(
            getattr(type(controller), name) is getattr(ModelController, name)
            for name in _TICK_METHODS
        )
        # reset() makes the QP: before it there is none yet
        and type(getattr(controller, "qp", None)) in (ForceQP, type(None))
        and type(controller.command) is SpeedCommand
    )


class CompiledLoop:
    """One run's compiled loop (:func:`run_ticks`), its arguments bound once.

    The record's buffers are the loop's own (``sens``, ``tick_*``); ``driver`` is the run's
    :class:`quadsim.drives.dcmotor.Driver` or None (ideal torque motors).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        controller: object,
        actuators: np.ndarray,
        sub: int,
        buffers: dict[str, np.ndarray],
        driver: object | None = None,
        push: tuple[int, np.ndarray] | None = None,
    ) -> None:
        c = controller
        qp = c.qp
        # A configuration MuJoCo refuses (an invalid integrator, a model too large for its
        # memory) raises FatalError here, through the bindings, as in the Python loop; a copy
        # is stepped, so the run itself is untouched.
        probe = mujoco.MjData(model)
        mujoco.mj_copyData(probe, model, data)
        mujoco.mj_step(model, probe)
        _install_error_handler()
        self.model, self.data, self.controller, self.sub = model, data, c, sub
        self.dt = float(model.opt.timestep)
        self.trunk = c.trunk
        self.qp_call = QPCall(qp)
        self.qp_status = np.zeros(4, dtype=np.int64)
        self.qp_status[0] = qp.failures
        self.head = (MJ_STEP, MJ_STEP1, MJ_STEP2, DAQP_QUADPROG, model._address, data._address)
        nothing = np.zeros(0)
        push_tick, push_force = (-1, np.zeros(3)) if push is None else (push[0], _f64(push[1]))
        cfg, gait = c.config, c.gait
        self.state = (
            data.sensordata, data.qpos, data.qvel, data.qacc, data.xmat, data.subtree_com,
            data.site_xpos, data.cdof, data.ctrl, data.act, data.xfrc_applied, push_tick,
            push_force,
            _i64(c.touch), c._site_ids, c.v_avg, c.v_alpha, c.pf, c._touch, c.state, c.t_lift,
            c.t_lo, c.t_contact, c.t_seek, c.p1, c.flight, gait.period, cfg.force_ramp,
            cfg.contact_force, TOUCHDOWN_TOLERANCE, c.stance, c.scale, c._lifting,
            gait.start_time, _f64(c.offsets), c.phase,
            c.table, cfg.touchdown_speed, c.ref, c.trunk, c.r_des, c.p_ref, c._cmd, c.dt,
            cfg.position_error_max, c.sway_state, c._gains, c.mass, GRAVITY, c.inertia,
            c.hips, c.leg_mass, c.wrench, qp.weight, REGULARISATION, SMOOTHING, qp.f,
            qp.force_min, qp.force_max, qp.a, qp.h, qp.g, qp.upper, qp.lower, qp.sense,
            float(cfg.sway), c.mid_swing, c.signs,
            c.stance_half, c.neutral, c.gains.foothold_k, cfg.foothold_max, c.foot_radius,
            c.footholds, c.shift, c.jac, c.kp_s, c.kd_s, _i64(c.dof), c.limit, c.tau,
            c.foot_ref, c.compensate, c.damping, c.friction, FRICTION_SPEED, c._jac_roots,
            c._jac_chains, c._jac_len,
        )  # fmt: skip
        if driver is None:
            drive = (False, nothing, nothing, False, np.zeros(0, np.int64),
                     np.zeros(0, np.int64), nothing, nothing, nothing, np.zeros(12),
                     nothing)  # fmt: skip
        else:
            drive = (True, _f64(driver.inv_ratio), _f64(driver.u_max), driver.hot,
                     _i64(driver.thermal), _i64(driver.temp_adr), _f64(driver.ambient),
                     _f64(driver.alpha), _f64(driver.base), np.zeros(12),
                     np.full(driver.thermal.size, np.nan))  # fmt: skip
        self.drive_cmd, self.drive_temp = drive[-2], drive[-1]
        if c.terrain is None:
            tp, field = np.zeros(13), np.zeros((2, 2))
        else:
            tp, field = c._tp, c._field
        self.ground = (c.terrain is not None, tp, field, c.ground, c._was_stance,
                       np.ascontiguousarray(c._front), c._span, GROUND_FILTER, c.level,
                       c.tilt, c._rates, c.z_ref, c.edge_side, MAX_FAILURES)  # fmt: skip
        self.driver = driver
        b = buffers
        self.tail = (_i64(actuators), *drive, b["sens"], b["stance"], b["phase"], b["foot"],
                     b["cmd"], b["temp"], self.qp_call.x, self.qp_call.result_i32,
                     self.qp_status)  # fmt: skip

    def _references(self, start: int, stop: int, t_offset: int) -> tuple[np.ndarray, ...]:
        """The command of every tick from step ``start`` to ``stop`` (the Python tick's)."""
        c, dt = self.controller, self.dt
        ticks = range(start, stop, self.sub)
        n = len(ticks)
        v, a = np.empty(n), np.empty(n)
        if c.plan is None:
            for i, k in enumerate(ticks):
                v[i], a[i] = c.command.at((k + t_offset) * dt)
            return v, a, np.zeros(n, dtype=bool), np.zeros(n), np.zeros(n), np.zeros(n), False
        steps, z, vz, az = np.empty(n, dtype=bool), np.empty(n), np.empty(n), np.empty(n)
        for i, k in enumerate(ticks):
            t = (k + t_offset) * dt
            v[i], a[i] = c.command.at(t)
            steps[i] = c.plan.steps_at(t)
            z[i], vz[i], az[i] = c.plan.height_at(t)
        return v, a, steps, z, vz, az, True

    def advance(
        self, start: int, stop: int, *, t_offset: int = 0, record: bool = True
    ) -> tuple[int, int, bool]:
        """Step from step ``start`` to ``stop`` (a whole span of ticks).

        The time of step k is ``(k + t_offset) dt`` (the settling's t < 0).

        Returns:
          (the step reached, the ticks done, whether the accelerations became non-finite).

        Raises:
          SimulationError: The stance QP failed too often.
          ReachError: A swing plan found no pose for its foothold.
        """
        c, data = self.controller, self.data
        self.k, self.tick = start, 0
        refs = self._references(start, stop, t_offset)
        self.qp_call.refresh()
        problem, result = self.qp_call.addresses
        k, stage = start, 0
        _stepping.data = data
        try:
            while True:
                k, tick, why, n_lift = run_ticks(
                    *self.head, problem, result, k, stop, start, t_offset, self.sub, self.dt,
                    stage, record, *refs, *self.state, *self.tail, *self.ground,
                )  # fmt: skip
                self.k, self.tick = k, tick
                if why == LIFT:
                    # The lift-off's swing plan (path, inverse kinematics, eq. 9 tables) in Python.
                    rot = data.xmat[self.trunk].reshape(3, 3)
                    t = (k + t_offset) * self.dt
                    c._plan(c._lifting[:n_lift].tolist(), t, rot, data.qpos[0:3], c._cmd[0])
                    stage = 2
                elif why == LANDED:
                    c.qp.set_normals(c._normals(data))
                    self.qp_call.refresh()
                    problem, result = self.qp_call.addresses
                    stage = 1
                else:
                    break
        finally:  # also when a swing plan raised: the run's record and meta stay true
            _stepping.data = None
            self._sync()
        if why == QP_FAILED:
            raise too_many_failures(int(self.qp_status[0]), int(self.qp_status[1]))
        return k, tick, why == DIVERGED

    def _sync(self) -> None:
        """The QP failures and the drives' last command back to their Python owners."""
        c = self.controller
        failures = int(self.qp_status[0])
        if failures != c.qp_failures:
            if c.qp_failures == 0:
                c.first_qp_failure = int(self.qp_status[2]) * self.dt
            c.qp.failures = c.qp_failures = failures
        if self.driver is not None:
            self.driver.command = self.drive_cmd.copy()
            self.driver.temperature = self.drive_temp.copy()
