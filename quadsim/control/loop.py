"""The closed-loop simulation: a controller computes joint torques inside MuJoCo's step loop.

Every ``n = round(1 / (rate * timestep))`` integration steps the loop calls ``mj_step1``
(positions and velocities: kinematics, Jacobians, position sensors of the current state), asks
the controller for torques, writes them as the motors' controls and finishes the step with
``mj_step2``; the other n - 1 steps hold the torques. Sensors are copied after every step:
sample k holds the sensors of the state before step k and the torque applied during it, the
same alignment as :func:`quadsim.sim.run`.

The model controller runs the same loop compiled (:mod:`quadsim.control.compiled`: a chunk
per call, the same numbers); this Python loop serves any other
:class:`~quadsim.control.interface.Controller`.

The torque in the record is the ``jointactuatorfrc`` sensor of a motor, i.e. exactly what the
actuator applied after MuJoCo clamped it to the drive's limit: there is no servo damping to
subtract. Runs are deterministic: the same inputs give the same numbers.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import queue
import sys
import threading
from collections.abc import Callable

import mujoco
import numpy as np

from quadsim.control import compiled
from quadsim.control.interface import Controller
from quadsim.control.swing import reachable
from quadsim.errors import ConfigError, ReachError, SimulationError
from quadsim.gait import Gait, knee_of
from quadsim.kinematics import LegGeometry, inverse_kinematics
from quadsim.params import JOINTS, LEGS
from quadsim.robot.layout import scene_layout
from quadsim.sim import (
    Record,
    SensorLayout,
    check_chunk,
    check_run_args,
    emit_chunk,
    fall_height,
    leg_geometries,
    record_buffers,
    run_meta,
    store_sensors,
)
from quadsim.terrain import Terrain


def steps_per_tick(model: mujoco.MjModel, rate_hz: float) -> int:
    """Integration steps per control tick for a requested rate.

    Raises:
      ConfigError: The rate is below 500 Hz or above the integration rate.
    """
    dt = float(model.opt.timestep)
    if dt > 1.0 / 500.0:
        raise ConfigError(
            f"sim.timestep = {dt:g} s allows at most {1.0 / dt:g} Hz of control; the model "
            "controller runs at >= 500 Hz: valid range (0, 0.002] s, or --control servo"
        )
    if not 500.0 <= rate_hz <= 1.0 / dt * (1 + 1e-9):
        raise ConfigError(
            f"control.rate_hz = {rate_hz:g}; valid range [500, {1.0 / dt:g}] Hz with "
            f"timestep {dt:g} s"
        )
    n = max(1, int(round(1.0 / (rate_hz * dt))))
    # The rounding may not drop the rate below the 500 Hz floor.
    while n > 1 and 1.0 / (n * dt) < 500.0 * (1 - 1e-9):
        n -= 1
    return n


SETTLE_TIME = 0.5
"""Simulated time before t = 0 in which the robot settles onto its feet [s]: a run starts in
contact equilibrium, the feet resting on the ground under the load they carry (issue #22
item 11). The settling is simulated like the run, with the same controller at t < 0 (standing:
no step, no speed), and not recorded; t = 0 is its end."""


def settle_steps(model: mujoco.MjModel, settle: float, sub: int = 1) -> int:
    """Integration steps of the settling, a whole number of control ticks [-]."""
    if not (np.isfinite(settle) and settle >= 0.0):
        raise ConfigError(f"settle = {settle!r} s; valid range [0, inf) s")
    n = int(round(settle / float(model.opt.timestep)))
    return n - n % sub


def _settle(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    controller: Controller,
    act: np.ndarray,
    sub: int,
    settle: float,
    command: Callable[[np.ndarray], np.ndarray] | None = None,
    fast: compiled.CompiledLoop | None = None,
) -> None:
    """Step the standing robot from t = -settle to t = 0 (see :data:`SETTLE_TIME`).

    Raises:
      SimulationError: The settling diverged (the robot cannot stand in its initial pose).
    """
    n = settle_steps(model, settle, sub)
    dt = float(model.opt.timestep)
    if fast is not None:
        fast.advance(0, n, t_offset=-n, record=False)
    else:
        for k in range(n):
            if k % sub == 0:
                mujoco.mj_step1(model, data)
                tau = controller.compute((k - n) * dt, data)
                data.ctrl[act] = tau if command is None else command(tau)
                mujoco.mj_step2(model, data)
            else:
                mujoco.mj_step(model, data)
    if not (np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()):
        raise SimulationError(
            f"the robot did not settle on its feet in the {settle:g} s before t = 0: the "
            "simulation diverged (its initial pose cannot stand)",
            time_s=0.0,
        )
    data.time = 0.0


def _check_torque_driven(model: mujoco.MjModel, layout: SensorLayout) -> None:
    """The joint actuators are torque motors, or current-commanded dcmotors.

    A dcmotor (quadsim.drives.dcmotor) takes its ``ff`` input: its control is the motor
    torque (quadsim.drives.dcmotor.Driver).
    """
    act = layout.actuator
    motor = (
        np.all(model.actuator_gainprm[act, 0] == 1.0)
        and np.all(model.actuator_biasprm[act, :3] == 0.0)
        and np.all(model.actuator_gear[act, 0] == 1.0)
    )
    dc = np.all(model.actuator_gaintype[act] == mujoco.mjtGain.mjGAIN_DCMOTOR) and np.all(
        model.actuator_ctrlspec[act] == int(mujoco.mjtCtrlInput.mjINPUT_FF)
    )
    if dc:
        return
    if not motor:
        raise ConfigError(
            "closed-loop control needs torque-driven joints (motor actuators); load the scene "
            "with quadsim.model.load_scene(actuation='torque') or compile_scene(..., "
            "actuation='torque')"
        )


def run(
    model: mujoco.MjModel,
    controller: Controller,
    gait: Gait,
    duration: float,
    *,
    initial_qpos: np.ndarray | None = None,
    record_every: int = 1,
    chunk_seconds: float = 1.0,
    on_chunk: Callable[[Record], None] | None = None,
    check_fall: bool = True,
    push: tuple[float, np.ndarray] | None = None,
    terrain: Terrain | None = None,
    settle: float = SETTLE_TIME,
) -> Record:
    """Simulate ``duration`` seconds with ``controller`` driving the joints.

    Args:
      model: A torque-driven quadsim scene (``load_scene(actuation='torque')``).
      controller: Computes the joint torques (:class:`~quadsim.control.interface.Controller`).
      gait: The gait the controller follows (stored in the record for the analysis).
      duration: Simulated time [s].
      initial_qpos: Initial generalised positions (default: the ``home`` keyframe).
      record_every: Keep every k-th step (1: every step).
      chunk_seconds: Simulated time between divergence checks and ``on_chunk`` calls [s].
      on_chunk: Called with each chunk's record as soon as it is simulated. Beside the
        compiled loop it runs on a thread of its own while the next chunk steps (it must not
        read the controller or the data): its error stops the run at the next chunk's
        hand-over, and the run returns only after its last call.
      check_fall: Stop when the trunk falls to the ground.
      push: (time [s], impulse on the trunk, world frame (3,) [N s]): applied as a constant
        force over the control tick that starts at that time.
      terrain: The ground of the scene: a fall is the trunk reaching the ground under it.
      settle: Simulated time before t = 0 to settle onto the feet (:data:`SETTLE_TIME`) [s].

    Returns:
      The whole record.

    Raises:
      ConfigError: Bad arguments (before anything runs).
      SimulationError: The run diverged or fell; names the simulated time.
    """
    check_run_args(duration, record_every, chunk_seconds)
    model = copy.copy(model)
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    layout = SensorLayout.of(model)
    _check_torque_driven(model, layout)
    drives = bool(np.any(model.actuator_gaintype[layout.actuator] == mujoco.mjtGain.mjGAIN_DCMOTOR))
    if drives:
        from quadsim.drives.dcmotor import Driver, ModelDrives

        driver = Driver(ModelDrives.of(model))
    dt = float(model.opt.timestep)
    sub = steps_per_tick(model, controller.rate_hz)
    nstep = int(round(duration / dt))
    # Whole ticks per chunk, so a chunk never ends inside a tick.
    per_chunk = max(1, int(round(chunk_seconds / (sub * dt)))) * sub
    time = np.arange(nstep) * dt
    out = record_buffers(time[::record_every])
    # A motor's sensor is the torque applied: one array serves both fields (12 MB a minute).
    out["torque_sensor"] = out["torque"]
    min_height = fall_height(model) if check_fall else -np.inf

    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    if initial_qpos is not None:
        data.qpos[:] = initial_qpos
    mujoco.mj_forward(model, data)
    controller.reset(model, data)
    act = layout.actuator
    command = None
    if drives:
        command = lambda tau: driver(tau, data.act)  # noqa: E731
    # The divergence check reads rows (trunk pos, quat, joints) built from the sensors.
    checked = dataclasses.replace(layout, joint_qpos=np.arange(7, 19), joint_dof=np.arange(6, 18))
    trunk = scene_layout(model).base
    push_tick = None if push is None else int(round(push[0] / (sub * dt)))
    push_force = None if push is None else np.asarray(push[1], dtype=float) / (sub * dt)

    ntick = -(-per_chunk // sub)
    sens = np.empty((per_chunk, model.nsensordata))
    tick_stance = np.empty((ntick, 4), dtype=bool)
    tick_phase = np.empty((ntick, 4))
    tick_qref = np.empty((ntick, 12))
    tick_qdref = np.empty((ntick, 12))
    tick_foot = np.empty((ntick, 4, 3))
    if drives:
        out["motor_cmd"] = np.empty_like(out["q"])
        out["winding_temp"] = np.full_like(out["q"], np.nan)
        tick_cmd = np.empty((ntick, 12))
        tick_temp = np.full((ntick, 12), np.nan)
        hot, thermal = driver.hot, driver.thermal
        act_all = data.act
    fast = None
    if compiled.supports(controller):
        # The whole chunk in one compiled call (quadsim.control.compiled): the same numbers.
        tick_qref[:] = np.nan
        tick_qdref[:] = np.nan
        buffers = {"sens": sens, "stance": tick_stance, "phase": tick_phase, "foot": tick_foot}
        if drives:
            buffers |= {"cmd": tick_cmd, "temp": tick_temp}
        else:
            buffers |= {"cmd": np.zeros((1, 12)), "temp": np.zeros((1, 12))}
        fast = compiled.CompiledLoop(
            model, data, controller, act, sub, buffers, driver if drives else None,
            None if push_tick is None else (push_tick, push_force),
        )  # fmt: skip
    _settle(model, data, controller, act, sub, settle, command, fast)
    geoms = leg_geometries(model)
    filled = 0
    # The loop's names bound once: each attribute lookup costs a tick ~0.05-0.3 us.
    step, step1, step2 = mujoco.mj_step, mujoco.mj_step1, mujoco.mj_step2
    ctrl, sensordata, qacc = data.ctrl, data.sensordata, data.qacc  # views of data's buffers
    # The compiled loop releases the GIL: the chunks' consumer (the logs) runs on a thread of
    # its own beside it, as the servo mode's rollout thread lets it (docs/performance.md).
    handoff = _Handoff(on_chunk) if fast is not None and on_chunk is not None else None
    emit = on_chunk if handoff is None else handoff
    finished = False
    try:
        for start in range(0, nstep, per_chunk):
            stop = min(nstep, start + per_chunk)
            for w in data.warning:
                w.number = 0
            failure: SimulationError | None = None
            k = start
            tick = 0
            try:
                if fast is not None:
                    k, tick, _ = fast.advance(start, stop)
                while fast is None and k < stop:
                    step1(model, data)
                    if drives:
                        ctrl[act] = driver(controller.compute(k * dt, data), act_all)
                        tick_cmd[tick] = driver.command
                        if hot:
                            tick_temp[tick, thermal] = driver.temperature
                    else:
                        ctrl[act] = controller.compute(k * dt, data)
                    if push_tick is not None:
                        if k // sub == push_tick:
                            data.xfrc_applied[trunk, 0:3] = push_force
                        elif k // sub == push_tick + 1:
                            data.xfrc_applied[trunk, 0:3] = 0.0
                    step2(model, data)
                    row = k - start
                    sens[row] = sensordata
                    tick_stance[tick] = controller.stance
                    tick_phase[tick] = controller.phase
                    tick_qref[tick] = controller.q_ref if controller.q_ref is not None else np.nan
                    tick_qdref[tick] = (
                        controller.qd_ref if controller.qd_ref is not None else np.nan
                    )
                    tick_foot[tick] = (
                        controller.foot_ref if controller.foot_ref is not None else np.nan
                    )
                    k += 1
                    more = min(sub - 1, stop - k)
                    for _ in range(more):
                        step(model, data)
                        row += 1
                        sens[row] = sensordata
                    k += more
                    tick += 1
                    # One reduction: a non-finite sum means a non-finite (or exploding) qacc.
                    if not math.isfinite(qacc.sum()):
                        break
            except (SimulationError, ReachError) as exc:
                if fast is not None:
                    k, tick = fast.k, fast.tick
                # The controller gave up (its QP failed), or the robot left the legs' reach (a
                # swing plan from a fallen trunk): the run failed there, not its input.
                failure = SimulationError(
                    f"the controller failed at t = {k * dt:.4f} s: {exc}", time_s=k * dt
                )
            n = k - start
            s = sens[:n]
            qpos_like = np.concatenate(
                [s[:, layout.trunk_pos], s[:, layout.trunk_quat], s[:, layout.pos]], axis=1
            )
            qvel_like = np.concatenate(
                [s[:, layout.trunk_linvel], s[:, layout.trunk_angvel], s[:, layout.vel]], axis=1
            )
            warned = [
                (mujoco.mjtWarning(i).name, w.number)
                for i, w in enumerate(data.warning)
                if w.number
            ]
            if failure is None:
                try:
                    floor = min_height
                    if terrain is not None and check_fall:
                        floor = min_height + terrain.height(qpos_like[:, 0], qpos_like[:, 1])
                    check_chunk(
                        warned, qpos_like, qvel_like, time[start : start + n], checked, floor
                    )
                    if n < stop - start or not np.isfinite(data.qacc).all():
                        raise SimulationError(
                            f"simulation diverged at t = {k * dt:.4f} s: non-finite accelerations",
                            time_s=k * dt,
                        )
                except SimulationError as exc:
                    failure = exc
            if failure is not None and drives:
                failure = _with_drive_limits(failure, tick_cmd[:tick], driver.u_max)
            steps = np.arange(start, start + n)
            rows = steps[steps % record_every == 0]
            if failure is not None and failure.time_s is not None:
                rows = rows[time[rows] < failure.time_s - 0.5 * dt]
                rows = rows[np.isfinite(sens[rows - start]).all(axis=1)]
            k0, k1 = filled, filled + rows.size
            store_sensors(out, k0, sens[rows - start], layout)
            ticks = (rows - start) // sub
            out["stance"][k0:k1] = tick_stance[ticks]
            out["phase"][k0:k1] = tick_phase[ticks]
            q_ref, qd_ref = tick_qref[ticks], tick_qdref[ticks]
            if np.isnan(q_ref).all() and k1 > k0 and np.isfinite(tick_foot[ticks]).all():
                q_ref, qd_ref = _joint_references(
                    gait, geoms, tick_foot[ticks], out, slice(k0, k1), dt * record_every
                )
            out["q_ref"][k0:k1] = np.where(np.isnan(q_ref), out["q"][k0:k1], q_ref)
            out["qd_ref"][k0:k1] = np.where(np.isnan(qd_ref), out["qd"][k0:k1], qd_ref)
            if drives:
                out["motor_cmd"][k0:k1] = tick_cmd[ticks]
                out["winding_temp"][k0:k1] = tick_temp[ticks]
            filled = k1
            emit_chunk(emit, out, slice(k0, k1), dt, gait, failure)
        finished = True
    finally:
        if handoff is not None:
            handoff.close(raise_error=finished)
    meta = run_meta(model, gait, nstep, record_every) | {
        "control_rate_hz": 1.0 / (sub * dt),
        "settle_s": settle_steps(model, settle, sub) * dt,
        "qp_failures": int(getattr(controller, "qp_failures", 0)),
        "first_qp_failure_s": getattr(controller, "first_qp_failure", None),
    }
    return Record(**out, timestep=dt, gait=gait, meta=meta)


class _Handoff:
    """Calls ``on_chunk`` on a thread of its own, in order, while the loop steps on.

    At most two chunks wait. After an error of ``on_chunk`` no later chunk reaches it; the
    error is raised by the next hand-over or by :meth:`close`. The interpreter's switch
    interval is lowered while the thread runs, or the loop would wait up to 5 ms for the GIL
    each time it returns from compiled code.
    """

    def __init__(self, on_chunk: Callable[[Record], None]) -> None:
        self._on_chunk = on_chunk
        self._queue: queue.Queue[Record | None] = queue.Queue(maxsize=2)
        self._error: BaseException | None = None
        self._raised = False
        self._cancel = threading.Event()
        self._switch = sys.getswitchinterval()
        self._set = min(self._switch, 5e-4)
        sys.setswitchinterval(self._set)
        self._thread = threading.Thread(target=self._work, name="quadsim-chunks", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while (chunk := self._queue.get()) is not None:
            if self._error is None and not self._cancel.is_set():
                try:
                    self._on_chunk(chunk)
                except BaseException as exc:  # handed to the loop's thread
                    self._error = exc

    def _raise(self) -> None:
        if self._error is not None and not self._raised:
            self._raised = True
            raise self._error

    def __call__(self, chunk: Record) -> None:
        self._raise()
        self._queue.put(chunk)

    def close(self, raise_error: bool = True) -> None:
        """Wait for every chunk handed over; raise the consumer's error if ``raise_error``.

        ``raise_error`` is False when the run already failed: its error is the one that
        propagates. Interrupted while it waits (Ctrl-C), the chunks still waiting are dropped
        and the one being written finishes, so the consumer's files are never written from
        two threads.
        """
        try:
            self._queue.put(None)
            self._thread.join()
        except BaseException:
            self._cancel.set()
            while True:
                try:
                    self._queue.get_nowait()
                except queue.Empty:
                    break
            self._queue.put(None)
            self._thread.join()
            raise
        finally:
            # Only if nobody changed it since (another run in another thread, say).
            if sys.getswitchinterval() == self._set:
                sys.setswitchinterval(self._switch)
        if raise_error:
            self._raise()


def _with_drive_limits(
    failure: SimulationError, commands: np.ndarray, u_max: np.ndarray
) -> SimulationError:
    """``failure``, naming the joints whose drive sat at its current limit before it."""
    at = np.abs(commands) >= u_max * (1.0 - 1e-9)
    hit = [JOINTS[j] for j in np.flatnonzero(at.mean(axis=0) > 0.05)] if len(at) else []
    if not hit:
        return failure
    return SimulationError(
        f"{failure} (drives in the loop: {', '.join(hit)} at their current limit over 5% of "
        "the last second's ticks; the drives may be too weak for this robot)",
        time_s=failure.time_s,
    )


def _joint_references(
    gait: Gait,
    geoms: dict[str, LegGeometry],
    feet: np.ndarray,
    out: dict[str, np.ndarray],
    rows: slice,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint references of the legs not in stance from their foot targets, NaN in stance.

    The target, world frame, is taken into each hip frame with the measured trunk pose and
    turned into joint angles by the analytic inverse kinematics; the rates are differences.
    """
    w, x, y, z = out["trunk_quat"][rows].T
    rot = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )
    rel = feet - out["trunk_pos"][rows][:, None, :]
    local = np.einsum("nba,nlb->nla", rot, rel)  # R^T (p - trunk)
    q_ref = np.full((rel.shape[0], 12), np.nan)
    qd_ref = np.full_like(q_ref, np.nan)
    stance = out["stance"][rows]
    for i, leg in enumerate(LEGS):
        g = geoms[leg]
        free = ~stance[:, i]
        if not free.any():
            continue
        target = reachable(g, local[:, i] - g.hip)
        try:
            q = inverse_kinematics(g, target, knee=knee_of(gait, g))
        except ReachError:
            # A fallen trunk can put a target inside the abduction offset, where no pose
            # reaches it: those samples get no reference (the record shows the measured q).
            q = np.full((target.shape[0], 3), np.nan)
            for n in np.flatnonzero(free):
                try:
                    q[n] = inverse_kinematics(g, target[n : n + 1], knee=knee_of(gait, g))[0]
                except ReachError:
                    pass
        cols = slice(3 * i, 3 * i + 3)
        q_ref[free, cols] = q[free]
        if q.shape[0] > 1:
            qd_ref[free, cols] = np.gradient(q, dt, axis=0)[free]
    return q_ref, qd_ref
