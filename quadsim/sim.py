"""Run the scene with the position servos following a gait, and record what ADAMS would plot.

The setpoints of the whole run are known before it starts, so the steps run inside
``mujoco.rollout`` (C, no Python per step), one simulated second at a time: after each chunk the
state is checked for divergence and handed to ``on_chunk`` (logging, progress) before the next.

Each servo is MuJoCo's position actuator, tau = kp (ctrl - q) - kv qdot. Sending
ctrl = q_ref + (kv / kp) qd_ref turns it into a PD servo with velocity feed-forward,
tau = kp (q_ref - q) + kv (qd_ref - qdot), without any per-step Python.

Sample k of a record is the state at t_k = k * timestep together with the sensors MuJoCo
evaluates in that state before step k (torques applied during step k, contact forces of that
state); ``mujoco.rollout``'s sensor array is aligned this way (see shared API notes).
"""

from __future__ import annotations

import copy
import queue
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np
from mujoco import rollout

from quadsim.errors import ConfigError, SimulationError
from quadsim.gait import Gait, check_reach, setpoints
from quadsim.kinematics import LegGeometry
from quadsim.model import has_rotor_numeric, joint_torque_limit, rotor_inertia
from quadsim.params import JOINTS, LEGS
from quadsim.robot import chain
from quadsim.robot.layout import base_depth, scene_layout

CONTACT_THRESHOLD = 1.0
"""A foot is in contact when its normal force exceeds this [N]."""


@dataclass
class Record:
    """Time series of one run; arrays share their first axis (samples)."""

    time: np.ndarray
    """Simulated time, shape (N,) [s]."""
    q: np.ndarray
    """Joint angles (N, 12) [rad], model joint order (``JOINTS``)."""
    qd: np.ndarray
    """Joint velocities (N, 12) [rad/s]."""
    torque: np.ndarray
    """Joint driving torque that acted during each step (N, 12) [N m]: the
    ``jointactuatorfrc`` sensor less the servo damping's implicit-integration share."""
    torque_sensor: np.ndarray
    """The ``jointactuatorfrc`` sensors as MuJoCo reports them, evaluated at the
    start-of-step velocity (N, 12) [N m]."""
    q_ref: np.ndarray
    """Servo position setpoints (N, 12) [rad]."""
    qd_ref: np.ndarray
    """Servo velocity feed-forward as used, after the speed limit (N, 12) [rad/s]."""
    foot_force: np.ndarray
    """Normal contact force per foot (N, 4) [N], legs in ``LEGS`` order."""
    contact: np.ndarray
    """Foot contact flag (N, 4), force above ``CONTACT_THRESHOLD``."""
    stance: np.ndarray
    """Planned stance per leg (N, 4); True before the gait starts."""
    phase: np.ndarray
    """Gait phase per leg (N, 4) [-]."""
    trunk_pos: np.ndarray
    """Trunk origin in the world (N, 3) [m]."""
    trunk_quat: np.ndarray
    """Trunk orientation (N, 4), (w, x, y, z)."""
    trunk_linvel: np.ndarray
    """Trunk linear velocity, world frame (N, 3) [m/s]."""
    trunk_angvel: np.ndarray
    """Trunk angular velocity, world frame (N, 3) [rad/s]."""
    timestep: float
    """Integration step [s]."""
    gait: Gait
    """The gait that drove the run."""
    meta: dict = field(default_factory=dict)
    """Run facts: commanded speed, gait start time, model name."""
    motor_cmd: np.ndarray | None = None
    """Drives in the loop only (quadsim.drives.dcmotor): the current command as motor torque,
    ``ctrl`` = joint torque / ratio, held over each control tick (N, 12) [N m]."""
    winding_temp: np.ndarray | None = None
    """Drives in the loop only: winding temperature at each tick's start (N, 12) [C], NaN for
    a drive without a thermal state."""

    def __len__(self) -> int:
        return int(self.time.shape[0])

    def qpos(self, model: mujoco.MjModel, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        """Generalised positions of a quadsim scene at the given samples, shape (n, nq).

        They are not stored: the trunk pose and joint angles sensors already hold them.
        """
        q = self.q[rows]
        out = np.zeros((q.shape[0], model.nq))
        lay = scene_layout(model)
        trunk = model.body(lay.base)
        if trunk.jntnum[0] == 1 and model.jnt_type[trunk.jntadr[0]] == mujoco.mjtJoint.mjJNT_FREE:
            adr = model.jnt_qposadr[trunk.jntadr[0]]
            out[:, adr : adr + 3] = self.trunk_pos[rows]
            out[:, adr + 3 : adr + 7] = self.trunk_quat[rows]
        out[:, model.jnt_qposadr[lay.joints]] = q
        return out

    def slice(self, sl: slice) -> Record:
        """A view of samples ``sl`` (same metadata)."""
        kw = {}
        for name in ARRAY_FIELDS + DRIVE_FIELDS:
            if getattr(self, name) is not None:
                kw[name] = getattr(self, name)[sl]
        return Record(**kw, timestep=self.timestep, gait=self.gait, meta=self.meta)


ARRAY_FIELDS = (
    "time",
    "q",
    "qd",
    "torque",
    "torque_sensor",
    "q_ref",
    "qd_ref",
    "foot_force",
    "contact",
    "stance",
    "phase",
    "trunk_pos",
    "trunk_quat",
    "trunk_linvel",
    "trunk_angvel",
)

DRIVE_FIELDS = ("motor_cmd", "winding_temp")
"""The optional fields a run with drives in the loop adds."""


@dataclass(frozen=True)
class SensorLayout:
    """Where each quantity sits in the model's sensordata and qpos."""

    pos: np.ndarray
    vel: np.ndarray
    torque: np.ndarray
    foot: np.ndarray
    trunk_pos: np.ndarray
    trunk_quat: np.ndarray
    trunk_linvel: np.ndarray
    trunk_angvel: np.ndarray
    joint_qpos: np.ndarray
    joint_dof: np.ndarray
    actuator: np.ndarray

    @classmethod
    def of(cls, model: mujoco.MjModel) -> SensorLayout:
        """The layout of a quadsim model's sensors and joints."""

        def sens(name: str) -> np.ndarray:
            try:
                s = model.sensor(name)
            except KeyError:
                raise ConfigError(f"model has no sensor {name!r}; build it with quadsim") from None
            return np.arange(s.adr[0], s.adr[0] + s.dim[0])

        def each(fmt: str) -> np.ndarray:
            return np.concatenate([sens(fmt.format(j)) for j in JOINTS])

        def actuator(name: str) -> int:
            try:
                return model.actuator(name).id
            except KeyError:
                raise ConfigError(
                    f"model has no actuator {name!r}; build it with quadsim"
                ) from None

        actuators = np.array([actuator(j) for j in JOINTS])
        joints = model.actuator_trnid[actuators, 0]

        return cls(
            pos=each("{}_pos"),
            vel=each("{}_vel"),
            torque=each("{}_torque"),
            foot=np.concatenate([sens(f"{leg}_foot_force") for leg in LEGS]),
            trunk_pos=sens("trunk_pos"),
            trunk_quat=sens("trunk_quat"),
            trunk_linvel=sens("trunk_linvel"),
            trunk_angvel=sens("trunk_angvel"),
            joint_qpos=model.jnt_qposadr[joints].copy(),
            joint_dof=model.jnt_dofadr[joints].copy(),
            actuator=actuators,
        )


def record_buffers(time: np.ndarray) -> dict[str, np.ndarray]:
    """Empty arrays of a whole record sampled at ``time``, by field name (``ARRAY_FIELDS``).

    The record is allocated once and filled chunk by chunk; each chunk handed to ``on_chunk``
    is a view, so memory stays at one copy of the run (issue #6: 60 s under 400 MB).
    """
    n = time.shape[0]
    widths = {"foot_force": 4, "contact": 4, "stance": 4, "phase": 4, "trunk_quat": 4}
    widths.update(dict.fromkeys(("trunk_pos", "trunk_linvel", "trunk_angvel"), 3))
    out = {"time": time}
    for name in ARRAY_FIELDS[1:]:
        dtype = bool if name in ("contact", "stance") else float
        out[name] = np.empty((n, widths.get(name, 12)), dtype=dtype)
    return out


def store_sensors(out: dict[str, np.ndarray], k0: int, s: np.ndarray, layout: SensorLayout) -> None:
    """Write the measured fields of sensor rows ``s`` into records ``k0 ...`` of ``out``.

    Sets q, qd, torque_sensor, foot_force, contact and the trunk's pose and twist; the
    caller sets torque, the references, stance and phase.
    """
    k1 = k0 + s.shape[0]
    out["torque_sensor"][k0:k1] = s[:, layout.torque]
    out["q"][k0:k1] = s[:, layout.pos]
    out["qd"][k0:k1] = s[:, layout.vel]
    out["foot_force"][k0:k1] = s[:, layout.foot]
    out["contact"][k0:k1] = s[:, layout.foot] > CONTACT_THRESHOLD
    out["trunk_pos"][k0:k1] = s[:, layout.trunk_pos]
    out["trunk_quat"][k0:k1] = s[:, layout.trunk_quat]
    out["trunk_linvel"][k0:k1] = s[:, layout.trunk_linvel]
    out["trunk_angvel"][k0:k1] = s[:, layout.trunk_angvel]


def leg_geometries(model: mujoco.MjModel) -> dict[str, LegGeometry]:
    """Kinematic geometry of the four legs, read from the compiled model."""
    return chain.leg_geometries(model)


def fall_height(model: mujoco.MjModel) -> float:
    """Trunk origin height below which the robot has fallen on flat ground [m].

    The base's collision shapes 1 cm from the ground.
    """
    return base_depth(model, scene_layout(model).base) + 0.01


def damping_scheme(model: mujoco.MjModel) -> str:
    """How a quadsim model integrates its servos' damping.

    Returns:
      'consistent' (Euler with armature = timestep x kv, ``SimOptions.consistent_damping``),
      'implicit' (MuJoCo's implicit or implicitfast integrator) or 'explicit'.

    Raises:
      ConfigError: The armature was set for another timestep than the model's (the timestep
        was changed after the model was built).
    """
    layout = SensorLayout.of(model)
    kv = -model.actuator_biasprm[layout.actuator, 2]
    armature = model.dof_armature[layout.joint_dof]
    numerical = armature - rotor_inertia(model)
    euler = model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    if not euler and has_rotor_numeric(model) and np.any(numerical > 1e-5 * armature.max()):
        # Another integrator on top of the armature would damp twice (implicitfast) or log
        # the armature's reaction as torque (RK4).
        name = mujoco.mjtIntegrator(model.opt.integrator).name
        raise ConfigError(
            f"model.opt.integrator = {name}, but the model was built for consistent servo "
            "damping (joint armature dt x kv), which needs mjINT_EULER: build it with "
            "sim.consistent_damping = false to use another integrator"
        )
    if euler and np.any(numerical > 1e-12):
        dt = float(model.opt.timestep)
        # The MJCF keeps 6 significant digits of each number.
        if not np.allclose(numerical, dt * kv, rtol=1e-5, atol=1e-5 * float(armature.max())):
            built = float(np.median(numerical / kv))
            raise ConfigError(
                f"model.opt.timestep = {dt:g} s but the joints' armature (consistent servo "
                f"damping) was set for {built:g} s (or the servo gains were changed): build "
                f"the model with sim.timestep = {dt:g}, or call "
                "quadsim.model.set_consistent_damping(model) after editing it"
            )
        return "consistent"
    if model.opt.integrator in (
        mujoco.mjtIntegrator.mjINT_IMPLICIT,
        mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    ):
        return "implicit"
    return "explicit"


def servo_controls(model: mujoco.MjModel, q_ref: np.ndarray, qd_ref: np.ndarray) -> np.ndarray:
    """Actuator controls that realise PD with velocity feed-forward, shape (N, nu)."""
    layout = SensorLayout.of(model)
    kp = model.actuator_gainprm[layout.actuator, 0]
    kv = -model.actuator_biasprm[layout.actuator, 2]
    ctrl = np.zeros((q_ref.shape[0], model.nu))
    ctrl[:, layout.actuator] = q_ref + (kv / kp)[None, :] * qd_ref
    return ctrl


def check_chunk(
    warned: list[tuple[str, int]],
    qpos: np.ndarray,
    qvel: np.ndarray,
    times: np.ndarray,
    layout: SensorLayout,
    min_trunk_height: float | np.ndarray,
) -> None:
    """Raise SimulationError naming the first bad time and joint or body of a chunk.

    ``min_trunk_height`` is a height [m], or one per row (the ground under the trunk plus the
    clearance, on a terrain).
    """
    bad_rows = ~(np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1))
    fast = np.abs(qvel) > 1e3  # [rad/s or m/s]: far beyond any drive, a diverging solve
    bad_rows |= fast.any(axis=1)
    if bad_rows.any():
        k = int(np.argmax(bad_rows))
        row_q, row_v = qpos[k], qvel[k]
        name = "trunk"
        for j, adr, dof in zip(JOINTS, layout.joint_qpos, layout.joint_dof, strict=True):
            if not np.isfinite(row_q[adr]) or not np.isfinite(row_v[dof]) or abs(row_v[dof]) > 1e3:
                name = f"joint {j}"
                break
        raise SimulationError(
            f"simulation diverged at t = {times[k]:.4f} s: {name} has a non-finite or "
            f"runaway state (|qvel| > 1e3)",
            time_s=float(times[k]),
        )
    if warned:
        kinds = ", ".join(f"{n} x{c}" for n, c in warned)
        raise SimulationError(
            f"MuJoCo warned during t = {times[0]:.4f}..{times[-1]:.4f} s: {kinds}",
            time_s=float(times[0]),
        )
    floor = np.broadcast_to(min_trunk_height, qpos[:, 2].shape)
    low = qpos[:, 2] < floor
    if low.any():
        k = int(np.argmax(low))
        raise SimulationError(
            f"the trunk hit the ground at t = {times[k]:.4f} s, x = {qpos[k, 0]:.3f} m (trunk "
            f"height {qpos[k, 2]:.3f} m < {floor[k]:.3f} m): the robot fell",
            time_s=float(times[k]),
        )


LOOKAHEAD = 3
"""Chunks whose controls are handed to the stepping thread ahead of the one processed."""


class _Stepper:
    """Steps the chunks in a thread of its own, ahead of their processing.

    ``mujoco.rollout`` releases the GIL, so while MuJoCo steps chunk k+1 (up to
    ``LOOKAHEAD`` chunks ahead) the calling thread checks and records chunk k and runs
    ``on_chunk`` (the logs). The chunks are stepped one after the other from the previous
    chunk's final state and warm start, as a plain loop would: the results are identical.
    """

    def __init__(
        self, model: mujoco.MjModel, data: mujoco.MjData, state0: np.ndarray, warm: np.ndarray
    ) -> None:
        self.model, self.data = model, data
        self.state0, self.warm = state0, warm
        self._controls: queue.SimpleQueue = queue.SimpleQueue()
        self._results: queue.SimpleQueue = queue.SimpleQueue()
        self._stopped = threading.Event()
        self._thread = threading.Thread(target=self._work, name="quadsim-rollout", daemon=True)
        self._switch = sys.getswitchinterval()
        self._set: float | None = None

    def feed(self, ctrl: np.ndarray) -> None:
        """Queue the controls of the next chunk, shape (nstep, nu)."""
        self._controls.put(ctrl)

    def start(self) -> None:
        # The stepping thread needs the GIL for a moment at each rollout call and return;
        # with the default 5 ms switch interval it would idle that long behind the logging.
        self._switch = sys.getswitchinterval()
        self._set = min(self._switch, 5e-4)
        sys.setswitchinterval(self._set)
        self._thread.start()

    def _work(self) -> None:
        model, data = self.model, self.data
        nstate = self.state0.size
        # Output buffers reused in a ring of LOOKAHEAD + 1, instead of fresh arrays per chunk
        # allocated here and freed by the other thread: the chunk being processed is at most
        # LOOKAHEAD chunks behind the one being stepped, so its slot is not written until
        # its processing is done and the next controls are fed.
        ring: list[tuple[np.ndarray, np.ndarray]] = []
        k = 0
        while not self._stopped.is_set():
            ctrl = self._controls.get()
            if ctrl is None:
                return
            try:
                n = ctrl.shape[0]
                if len(ring) <= LOOKAHEAD:
                    ring.append((np.empty((1, n, nstate)), np.empty((1, n, model.nsensordata))))
                slot = ring[k % (LOOKAHEAD + 1)]
                k += 1
                state, sensor = slot[0][:, :n], slot[1][:, :n]
                rollout.rollout(
                    model,
                    data,
                    self.state0,
                    ctrl[None],
                    initial_warmstart=self.warm,
                    state=state,
                    sensordata=sensor,
                )
                warned = [
                    (mujoco.mjtWarning(i).name, w.number)
                    for i, w in enumerate(data.warning)
                    if w.number > 0
                ]
                self.state0 = state[0, -1].copy()
                self.warm = data.qacc_warmstart.copy()
                self._results.put((state[0], sensor[0], warned))
                if not np.isfinite(self.state0).all():
                    # Diverged: the caller stops at this chunk; stepping on from NaN would
                    # only make MuJoCo print its warnings again.
                    self._results.put(SimulationError("stepping stopped at a non-finite state"))
                    return
            except BaseException as exc:  # handed to the processing thread
                self._results.put(exc)
                return

    def result(self) -> tuple[np.ndarray, np.ndarray, list[tuple[str, int]]]:
        """State (nstep, nstate), sensors (nstep, nsensordata) and warnings of the next chunk.

        The arrays are views into the ring: valid until the next chunk's controls are fed.
        """
        got = self._results.get()
        if isinstance(got, BaseException):
            raise got
        return got

    def stop(self) -> None:
        """Stop after the chunk being stepped, if any, and wait for the thread."""
        self._stopped.set()
        self._controls.put(None)
        if self._thread.is_alive():
            self._thread.join()
        # Only if nobody changed it since (another run in another thread, say).
        if self._set is not None and sys.getswitchinterval() == self._set:
            sys.setswitchinterval(self._switch)
        self._set = None


def check_run_args(duration: float, record_every: int, chunk_seconds: float) -> None:
    """Raise ConfigError naming a bad argument of a simulation run, before anything runs."""
    if not (isinstance(duration, int | float) and np.isfinite(duration) and duration > 0):
        raise ConfigError(f"duration = {duration!r}; valid range (0, inf) s")
    if not (isinstance(record_every, int) and record_every >= 1):
        raise ConfigError(f"record_every = {record_every!r}; valid: an integer >= 1")
    if not chunk_seconds > 0:
        raise ConfigError(f"chunk_seconds = {chunk_seconds!r}; valid range (0, inf) s")


@dataclass(frozen=True)
class _ServoTorque:
    """How the torque a servo applied is read from its actuator-force sensor.

    With implicit servo damping it acts at the end-of-step velocity: the torque that moved the
    joint during step k is the sensor's minus kv * (v[k+1] - v[k]) (MuJoCo docs, "Numerical
    integration"; docs/dynamics.md). In the consistent scheme that share is the armature's
    reaction dt kv qacc. With implicitfast a force-clamped actuator has no velocity
    derivative, so MuJoCo integrates it explicitly and its sensor reading is already the
    applied torque. A drive at its limit delivers the limit: the consistent scheme's armature
    acts on regardless (a numerical term, not the servo's), so the log takes the sensor's
    clamped actuator force there; it never exceeds the drive's limit.
    """

    implicit_kv: np.ndarray
    """Damping integrated implicitly per joint (0 if explicit) [N m s/rad]."""
    force_limit: np.ndarray
    """Sensor level beyond which the damping share is not subtracted [N m]."""
    drive_limit: np.ndarray
    """The drives' torque limits (inf if unlimited) [N m]."""

    @classmethod
    def of(cls, model: mujoco.MjModel, layout: SensorLayout) -> _ServoTorque:
        """Read the servos' damping and limits from a scene."""
        act = layout.actuator
        kv = -model.actuator_biasprm[act, 2]
        consistent = damping_scheme(model) == "consistent"
        implicit = consistent or model.opt.integrator in (
            mujoco.mjtIntegrator.mjINT_IMPLICIT,
            mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
        )
        limited = model.actuator_forcelimited[act].astype(bool)
        # The armature of the consistent scheme acts whether or not the servo force is
        # clamped; implicitfast drops the damping derivative of a clamped actuator.
        force_limit = np.where(
            limited & (not consistent), model.actuator_forcerange[act, 1], np.inf
        )
        drive_limit = np.where(limited, model.actuator_forcerange[act, 1], np.inf)
        return cls(kv if implicit else np.zeros(12), force_limit, drive_limit)

    def applied(self, raw: np.ndarray, dv: np.ndarray) -> np.ndarray:
        """Applied torque from the sensor's ``raw`` force and the step's velocity change."""
        free = np.abs(raw) < self.force_limit[None, :] * (1 - 1e-12)
        torque = raw - np.where(free, self.implicit_kv[None, :] * dv, 0.0)
        at_limit = np.abs(raw) >= self.drive_limit[None, :] * (1 - 1e-12)
        return np.where(at_limit, raw, torque)


def emit_chunk(
    on_chunk: Callable[[Record], None] | None,
    out: dict[str, np.ndarray],
    rows: slice,
    timestep: float,
    gait: Gait,
    failure: SimulationError | None,
) -> None:
    """Hand the chunk ``out[rows]`` to ``on_chunk``, then raise the run's ``failure`` if any.

    A failed chunk with no sample is not handed over; if ``on_chunk`` itself fails after the
    run failed, the run's failure is the error reported.
    """
    if on_chunk is not None and (failure is None or rows.stop > rows.start):
        chunk = Record(**{k: v[rows] for k, v in out.items()}, timestep=timestep, gait=gait)
        try:
            on_chunk(chunk)
        except Exception as exc:
            if failure is not None:
                raise failure from exc
            raise
    if failure is not None:
        raise failure


def run_meta(model: mujoco.MjModel, gait: Gait, nstep: int, record_every: int) -> dict:
    """The facts every record's ``meta`` holds about its run."""
    act = SensorLayout.of(model).actuator
    return {
        "duration_s": nstep * float(model.opt.timestep),
        "commanded_speed_mps": gait.speed,
        "gait_start_s": gait.start_time,
        "model": model.names[: model.names.index(b"\0")].decode() if model.names else "",
        "record_every": record_every,
        "rotor_inertia_kgm2": dict(zip(JOINTS, rotor_inertia(model).tolist(), strict=True)),
        "torque_limit_Nm": joint_torque_limit(model, act).tolist(),
        # Half the hips' fore-aft spacing: the span over which a ground's slope is read.
        "hip_x_m": float(np.mean([abs(g.hip[0]) for g in leg_geometries(model).values()])),
    }


def _rows_before(
    failure: SimulationError, rows: np.ndarray, start: int, time: np.ndarray, dt: float,
    sensor: np.ndarray, vel_next: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """The rows of a failed chunk whose state precedes the first bad one.

    So the INCOMPLETE logs run up to the failure instead of the last whole second. A sample
    whose next state is already bad has no torque (it needs v[k+1]): it would be refused by
    the logs and hide the divergence error.
    """
    limit = failure.time_s if failure.time_s is not None else time[start]
    rows = rows[time[start + rows] < limit - 0.5 * dt]
    good = np.isfinite(sensor[rows]).all(axis=1) & np.isfinite(vel_next[rows]).all(axis=1)
    return rows[: int(np.argmin(good)) if not good.all() else rows.size]


def run(
    model: mujoco.MjModel,
    gait: Gait,
    duration: float,
    *,
    record_every: int = 1,
    max_speed: float = 30.0,
    chunk_seconds: float = 1.0,
    on_chunk: Callable[[Record], None] | None = None,
    check_fall: bool = True,
    settle: float | None = None,
) -> Record:
    """Simulate ``duration`` seconds of ``gait`` on a scene model and record it.

    Args:
      model: Compiled scene (robot + ground) built by quadsim.
      gait: Gait to follow (start-up included: the gait proper begins at gait.start_time).
      duration: Simulated time [s].
      record_every: Keep every k-th step (1: every step).
      max_speed: Drive speed limit clipping the velocity feed-forward [rad/s].
      chunk_seconds: Simulated time per rollout call; divergence is checked and
        ``on_chunk`` called after each [s].
      on_chunk: Called with each chunk's record as soon as it is simulated.
      check_fall: Stop when the trunk falls to the ground.
      settle: Simulated time before t = 0 in which the servos hold the first setpoints and
        the robot settles onto its feet [s] (default
        :data:`quadsim.control.loop.SETTLE_TIME`).

    Returns:
      The whole record.

    Raises:
      ConfigError: Bad arguments (before anything runs).
      ReachError: The gait leaves a leg's workspace (before anything runs).
      SimulationError: The run diverged or fell; names the simulated time.
    """
    from quadsim.control.loop import SETTLE_TIME, settle_steps

    check_run_args(duration, record_every, chunk_seconds)
    settle = SETTLE_TIME if settle is None else settle
    model = copy.copy(model)
    # A reset would hide a divergence behind a fresh start; let it surface as NaN instead.
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    dt = float(model.opt.timestep)
    layout = SensorLayout.of(model)
    geoms = leg_geometries(model)
    check_reach(gait, geoms)
    nstep = int(round(duration / dt))
    time = np.arange(nstep) * dt
    servo = _ServoTorque.of(model, layout)
    min_height = fall_height(model) if check_fall else -np.inf

    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    # The servos start from the home pose: the Table-1 robot's is zero, an imported robot's
    # its stance.
    home = data.qpos[layout.joint_qpos].copy()
    home = None if not np.any(home) else home
    spec_full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(model, spec_full))
    mujoco.mj_getState(model, data, state0, spec_full)
    nq, nv = model.nq, model.nv
    per_chunk = max(1, int(round(chunk_seconds / dt)))
    out = record_buffers(time[np.arange(0, nstep, record_every)])
    filled = 0
    bounds = [(k, min(nstep, k + per_chunk)) for k in range(0, nstep, per_chunk)]

    def controls(start: int, stop: int) -> tuple:
        # Setpoints of this chunk only, padded by one sample each side so the central
        # differences equal those of the whole run.
        lo, hi = max(0, start - 1), min(nstep, stop + 1)
        sp = setpoints(gait, geoms, time[lo:hi], home)
        inner = slice(start - lo, start - lo + stop - start)
        q_ref = sp.q[inner]
        qd_ff = np.clip(sp.qd[inner], -max_speed, max_speed)
        return servo_controls(model, q_ref, qd_ff), q_ref, qd_ff, sp.stance[inner], sp.phase[inner]

    warm = data.qacc_warmstart.copy()
    nsettle = settle_steps(model, settle)
    if nsettle:
        # Settle onto the feet before t = 0 (quadsim.control.loop.SETTLE_TIME): the servos
        # hold the first setpoints, the run starts in contact equilibrium.
        hold = controls(0, 1)[0]
        settled = np.empty((1, nsettle, state0.size))
        rollout.rollout(
            model,
            data,
            state0,
            np.repeat(hold, nsettle, axis=0)[None],
            initial_warmstart=warm,
            state=settled,
        )
        state0, warm = settled[0, -1].copy(), data.qacc_warmstart.copy()
        if not np.isfinite(state0).all():
            raise SimulationError(
                f"the robot did not settle on its feet in the {settle:g} s before t = 0: the "
                "simulation diverged",
                time_s=0.0,
            )
        state0[0] = 0.0  # the settled state is t = 0
    stepper = _Stepper(model, data, state0, warm)
    prepared: dict[int, tuple] = {}

    def prepare(i: int) -> None:
        if i < len(bounds):
            prepared[i] = controls(*bounds[i])
            stepper.feed(prepared[i][0])

    # Stepping starts as soon as the first chunk's controls exist; the next ones are
    # prepared meanwhile (the setpoints of a 1 s chunk take ~7 ms).
    prepare(0)
    stepper.start()
    try:
        for i in range(1, LOOKAHEAD):
            prepare(i)
        for i, (start, stop) in enumerate(bounds):
            prepare(i + LOOKAHEAD)
            state, sensor, warned = stepper.result()
            _, q_ref, qd_ff, stance, phase = prepared.pop(i)
            failure: SimulationError | None = None
            try:
                qpos, qvel = state[:, 1 : 1 + nq], state[:, 1 + nq : 1 + nq + nv]
                check_chunk(warned, qpos, qvel, time[start:stop] + dt, layout, min_height)
            except SimulationError as exc:
                failure = exc
            keep = np.arange(start, stop)
            rows = keep[keep % record_every == 0] - start
            vel = sensor[:, layout.vel]
            vel_next = np.vstack([vel[1:], state[-1:, 1 + nq + layout.joint_dof]])
            if failure is not None:
                rows = _rows_before(failure, rows, start, time, dt, sensor, vel_next)
            k0, k1 = filled, filled + rows.size
            s = sensor[rows]
            out["torque"][k0:k1] = servo.applied(s[:, layout.torque], (vel_next - vel)[rows])
            store_sensors(out, k0, s, layout)
            out["q_ref"][k0:k1] = q_ref[rows]
            out["qd_ref"][k0:k1] = qd_ff[rows]
            out["stance"][k0:k1] = stance[rows]
            out["phase"][k0:k1] = phase[rows]
            filled = k1
            emit_chunk(on_chunk, out, slice(k0, k1), dt, gait, failure)
    finally:
        stepper.stop()
    meta = run_meta(model, gait, nstep, record_every) | {
        "max_speed_radps": max_speed,
        "settle_s": nsettle * dt,
    }
    return Record(**out, timestep=dt, gait=gait, meta=meta)


def concat(chunks: list[Record], meta: dict | None = None) -> Record:
    """Join chunk records in time order."""
    first = chunks[0]
    kw = {name: np.concatenate([getattr(c, name) for c in chunks]) for name in ARRAY_FIELDS}
    for name in DRIVE_FIELDS:
        if getattr(first, name) is not None:
            kw[name] = np.concatenate([getattr(c, name) for c in chunks])
    return Record(**kw, timestep=first.timestep, gait=first.gait, meta=dict(meta or first.meta))
