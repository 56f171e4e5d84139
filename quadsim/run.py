"""A run as one value, and the one path that prepares it for every entry point.

:class:`RunSpec` says everything a run is: the robot, the gait or mission, the terrain, the
control, the drives, the logs and the output. The CLI (``quadsim run``), sweep variants,
studies and the Python API build one and hand it to :func:`prepare`, which loads and checks
it all before anything is simulated or written:

1. the robot (:func:`quadsim.robot.load_robot`);
2. the gait (or the mission's), scaled to the robot when its file says so
   (:func:`quadsim.gait.scaled_to`), then the overrides;
3. the control mode, gain scale, push and terrain against each other;
4. the scene (robot -> scene, :func:`quadsim.robot.scene.robot_scene`);
5. the duration and recording against the gait and the step;
6. the reach check of the control mode: the servo mode plays the gait's open-loop foot path,
   which must stay inside every leg's workspace; the model controller plans its own
   footholds, so there the stride at the commanded speed must fit (:func:`stride_reach`).
   A request out of reach names the fix (the largest speed, the shortest period).

:func:`simulate` runs a prepared run in memory; :func:`quadsim.runner.run` runs it and writes
its logs and summary.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from quadsim import gait as gait_mod
from quadsim import locomotion
from quadsim.drives.dcmotor import DriveSet, load_drives
from quadsim.errors import ConfigError, ReachError
from quadsim.gait import Gait
from quadsim.kinematics import inverse_kinematics
from quadsim.params import RobotParams
from quadsim.robot import Robot, load_robot

if TYPE_CHECKING:
    from quadsim import sim
    from quadsim.mission import Mission, Plan
    from quadsim.terrain import Terrain

DEFAULT_DURATION = 10.0
"""Simulated time of a gait run that names none [s]."""
MAX_STEPS = 1_200_000
"""Longest run in integration steps (600 s at the design step of 0.5 ms): the record of the
whole run is held in memory, about 1.0 kB per step with the .rrd (measured,
docs/reliability.md), some 1.3 GB at this cap."""
MIN_PHASE_STEPS = 10
"""A stance or a swing must last at least this many integration steps."""
REACH_MARGIN = 0.995
"""The stride check keeps each foot within this fraction of its leg's reach (the swing
planner's margin, quadsim.control.swing.REACH_MARGIN) [-]."""
REFERENCE_LEG_MASS = 2.72
"""Mass of one leg of the reference robot, the paper's (housing 1.0 + thigh 1.2 + calf and
foot 0.52 kg, models/quadruped.toml) [kg]: the swing gains scale with a robot's leg mass
over this."""
REFERENCE_MASS = 25.4
"""Mass of the reference robot, Table 1 [kg]: the controller's forces scale with a robot's
mass over this."""


@dataclass(frozen=True)
class GaitOverrides:
    """Changes to the gait file's numbers (``--speed`` ... of ``quadsim run``), absolute."""

    speed: float | None = None
    """Commanded speed [m/s]: sets the step length for the period."""
    step_length: float | None = None
    """Step length [m]."""
    period: float | None = None
    """Gait period [s]."""
    step_height: float | None = None
    """Swing height [m]."""


@dataclass(frozen=True)
class Push:
    """A push on the trunk (model control)."""

    time: float
    """When [s]."""
    impulse: tuple[float, float, float]
    """Impulse, world frame [N s]."""


@dataclass(frozen=True)
class Control:
    """How the joints are driven."""

    mode: str | None = None
    """'model' or 'servo'; None: the gait file's ``[control] mode``."""
    gain_scale: float = 1.0
    """Multiplies every feedback gain of the active controller [-]."""
    push: Push | None = None
    """A push during the run (model control only)."""


@dataclass(frozen=True)
class Logs:
    """What the run records and writes."""

    mcap: bool = True
    """Write ``<name>.mcap`` (ROS 2 bag)."""
    rerun: bool = True
    """Write ``<name>.rrd``."""
    spawn: bool = False
    """Also stream to a live Rerun viewer."""
    record_every: int = 1
    """Keep every k-th integration step [-]."""
    progress: bool = True
    """Show progress on a terminal."""
    process: bool | None = None
    """Write the logs in a process of their own (quadsim.log_process) instead of on a thread
    of the stepping process (the same files). None or False: a thread; both control loops
    release the GIL while they step (the servo mode's rollout, the compiled model loop,
    quadsim.control.compiled), and the thread measured faster than the process
    (docs/performance.md)."""


@dataclass(frozen=True)
class Output:
    """Where the files go."""

    folder: Path | None = None
    """Output folder; None: simulate in memory, write nothing."""
    name: str | None = None
    """File stem; None: the gait's or the mission's name."""
    overwrite: bool = False
    """Replace another run's files in the folder."""
    reusable: bool = False
    """The folder is the documented default (``runs/trot``), reused without --overwrite."""


@dataclass(frozen=True)
class RunSpec:
    """One run, whole."""

    robot: str | Path | Robot | None = None
    """Robot name, robot file or model file (``--robot``), a loaded Robot, or None for the
    paper's."""
    params: str | Path | RobotParams | None = None
    """Table-1 parameters of the paper's robot (a file, or a value a study made)."""
    gait: str | Path | Gait = "trot"
    """Gait file, shipped gait name, or a Gait."""
    overrides: GaitOverrides = field(default_factory=GaitOverrides)
    """Changes to the gait's numbers, applied after it is scaled to the robot."""
    duration: float | None = None
    """Simulated time [s]; None: 10 s, or the mission's."""
    mission: str | Path | Mission | None = None
    """A mission (it sets the gait and the duration)."""
    terrain: str | Path | Terrain | None = None
    """A terrain; None: flat steel ground."""
    control: Control = field(default_factory=Control)
    """The control."""
    drives: str | Path | DriveSet | None = None
    """Drives in the loop (``--drives``: ``selected``, a drive file or a sizing drives.json,
    quadsim.drives.dcmotor), or a loaded DriveSet; None: ideal torque motors."""
    bus_voltage: float | None = None
    """Supply voltage of the drives in the loop [V] (``--bus-voltage``); None: the drive
    file's, else each drive's rated voltage."""
    ambient: float | None = None
    """Ambient temperature of the drives [C] (``--ambient``); None: the drive file's, else 25."""
    ground_friction: float | None = None
    """Overrides the ground's sliding friction coefficient [-] (a study's axis)."""
    logs: Logs = field(default_factory=Logs)
    """Recording."""
    output: Output = field(default_factory=Output)
    """Files."""


@dataclass
class Prepared:
    """A run checked and ready: everything :func:`simulate` needs."""

    spec: RunSpec
    """What was asked."""
    robot: Robot
    """The robot."""
    gait: Gait
    """The gait as it runs: scaled to the robot, overridden, in its control mode."""
    mode: str
    """'model' or 'servo'."""
    duration: float
    """Simulated time [s]."""
    model: mujoco.MjModel
    """The scene."""
    name: str
    """File stem."""
    mission: Mission | None = None
    """The mission, if any."""
    plan: Plan | None = None
    """The mission's references."""
    terrain: Terrain | None = None
    """The terrain (None: flat)."""
    push: tuple[float, np.ndarray] | None = None
    """(time [s], impulse (3,) [N s])."""
    scale: dict[str, float] = field(default_factory=dict)
    """The robot's size against the reference robot's: 'length', 'mass', 'leg_mass' [-]."""
    drives: DriveSet | None = None
    """Drives in the loop, None: ideal torque motors."""


def _ratio(value: float, reference: float) -> float:
    """Value / reference, exactly 1 for the reference itself (its own sums' round-off)."""
    r = value / reference
    return 1.0 if abs(r - 1.0) < 1e-9 else r


def robot_scale(robot: Robot) -> dict[str, float]:
    """A robot's size against the reference robot's (docs/robots.md)."""
    from quadsim.robot.load import REFERENCE_STANCE_HEIGHT

    leg_mass = float(np.mean([_leg_mass(robot, leg.name) for leg in robot.legs]))
    return {
        "length": _ratio(robot.stance_height, REFERENCE_STANCE_HEIGHT),
        "mass": _ratio(robot.mass, REFERENCE_MASS),
        "leg_mass": _ratio(leg_mass, REFERENCE_LEG_MASS),
    }


def _leg_mass(robot: Robot, leg: str) -> float:
    return float(robot.leg_masses[leg])


def _load_gait(spec: RunSpec) -> Gait:
    if isinstance(spec.gait, Gait):
        return spec.gait
    return gait_mod.load_gait(spec.gait)


def _robot(spec: RunSpec) -> Robot:
    if isinstance(spec.robot, Robot):
        return spec.robot
    if isinstance(spec.params, RobotParams):
        if spec.robot not in (None, "paper"):
            raise ConfigError("Table-1 parameters go with the paper's robot, not --robot")
        from quadsim.robot.load import table1_robot

        return table1_robot(spec.params)
    return load_robot(spec.robot, params_path=spec.params)


def prepare(spec: RunSpec) -> Prepared:
    """Load and check a run (see the module docstring); nothing is simulated or written.

    Raises:
      ConfigError / ReachError: Bad input, naming the flag or field and its valid range.
    """
    from quadsim.control.config import GAIN_SCALE_RANGE
    from quadsim.mission import load_mission
    from quadsim.robot.scene import robot_scene
    from quadsim.terrain import Terrain, load_terrain

    robot = _robot(spec)
    mission = spec.mission
    if mission is not None and not hasattr(mission, "segments"):
        mission = load_mission(mission)
    if mission is not None:
        clash = [k for k, v in vars(spec.overrides).items() if v is not None]
        if clash or spec.duration is not None:
            flag = "--" + (clash[0].replace("_", "-") if clash else "duration")
            raise ConfigError(f"{flag} with --mission: the mission sets the gait and the time")
        gait = gait_mod.load_gait(mission.gait)
    else:
        gait = _load_gait(spec)
    scale = robot_scale(robot)
    gait = gait_mod.scaled_to(gait, scale["length"], scale["mass"], scale["leg_mass"])
    o = spec.overrides
    for key, value in vars(o).items():
        if value is not None and not (isinstance(value, int | float) and math.isfinite(value)):
            raise ConfigError(f"--{key.replace('_', '-')} = {value!r}; must be a finite number")
    mode = locomotion.check_mode(spec.control.mode or gait.control.mode)
    if o.speed is not None:
        # One range, the true one: what the legs reach with this gait in this control mode.
        g0 = gait.with_overrides(period=o.period, step_height=o.step_height)
        top = max_speed(g0, robot, mode)
        if not 0.0 <= o.speed <= top:
            raise ConfigError(
                f"--speed = {o.speed:g} m/s; valid range [0, {math.floor(top * 100) / 100:.2f}] "
                f"m/s for gait {gait.name!r} (period {g0.period:g} s) on robot {robot.name!r} "
                f"({_why(mode)})"
            )
    gait = gait.with_overrides(
        speed=o.speed, step_length=o.step_length, period=o.period, step_height=o.step_height
    )
    gait = replace(gait, control=replace(gait.control, mode=mode))
    lo, hi = GAIN_SCALE_RANGE
    k = spec.control.gain_scale
    if not (isinstance(k, int | float) and math.isfinite(k) and lo <= k <= hi):
        raise ConfigError(f"--gain-scale = {k!r}; valid range [{lo:g}, {hi:g}]")
    terrain = spec.terrain
    if terrain is not None and not isinstance(terrain, Terrain):
        terrain = Terrain(load_terrain(terrain))
    if terrain is not None and terrain.spec.kind != "flat" and mode != "model":
        raise ConfigError(
            f"--terrain {terrain.spec.name}: the servo mode replays fixed setpoints and cannot "
            "follow the ground; use --control model, or --terrain flat"
        )
    if mission is not None and mode != "model":
        raise ConfigError("--mission needs the model controller (--control model)")
    if spec.control.push is not None and mode != "model":
        raise ConfigError("--push needs the model controller (--control model)")
    drives = None
    if spec.drives is None and (spec.bus_voltage is not None or spec.ambient is not None):
        flag = "--bus-voltage" if spec.bus_voltage is not None else "--ambient"
        raise ConfigError(f"{flag} needs --drives (the ideal motors have no voltage or heat)")
    if spec.drives is not None:
        if mode != "model":
            raise ConfigError("--drives needs the model controller (--control model)")
        drives = (
            spec.drives
            if isinstance(spec.drives, DriveSet)
            else load_drives(
                spec.drives, robot.kind, bus_voltage=spec.bus_voltage, ambient=spec.ambient
            )
        )
    try:
        model = robot_scene(robot, mode, terrain, drives=drives)
    except ValueError as exc:
        if isinstance(exc, ConfigError):
            raise
        msg = " ".join(str(exc).split())
        raise ConfigError(
            f"MuJoCo cannot compile this robot: {msg} (robot {robot.name!r})"
        ) from None
    if spec.ground_friction is not None:
        f = spec.ground_friction
        if not (math.isfinite(f) and 0.0 < f <= 10.0):
            raise ConfigError(f"ground friction = {f!r}; valid range (0, 10]")
        floors = [g for g in range(model.ngeom) if model.geom_bodyid[g] == 0]
        model.geom_friction[floors, 0] = f
    plan = None
    if mission is not None:
        plan = locomotion.mission_plan(mission, model, robot, gait)
        gait, duration = plan.gait, plan.duration
    else:
        duration = spec.duration if spec.duration is not None else DEFAULT_DURATION
    dt = float(model.opt.timestep)
    check_run(gait, duration, spec.logs.record_every, dt)
    if mode == "model":
        from quadsim.control import loop

        loop.steps_per_tick(model, gait.control.rate_hz)
    top = plan.top_speed if plan is not None else gait.speed
    check_reach(gait, robot, mode, top, overridden=o)
    push = None
    if spec.control.push is not None:
        p = spec.control.push
        impulse = np.asarray(p.impulse, dtype=float)
        if not (math.isfinite(p.time) and 0.0 <= p.time < duration):
            raise ConfigError(f"--push time = {p.time!r} s; valid range [0, {duration:g}) s")
        if not np.all(np.isfinite(impulse)) or np.abs(impulse).max() > 1000.0:
            raise ConfigError(
                f"--push impulse = {impulse.tolist()} N s; valid range [-1000, 1000] N s"
            )
        push = (float(p.time), impulse)
    name = spec.output.name or (mission.name if mission is not None else gait.name)
    return Prepared(
        spec=spec,
        robot=robot,
        gait=gait,
        mode=mode,
        duration=float(duration),
        model=model,
        name=name,
        mission=mission,
        plan=plan,
        terrain=terrain,
        push=push,
        scale=scale,
        drives=drives,
    )


def rerun_inputs(spec: RunSpec) -> dict | None:
    """A run's inputs as plain data (summary.json ``inputs``).

    :func:`spec_from_inputs` makes the same run from it (``quadsim sizing RUN --verify``). Files
    are stored by absolute path, shipped names as names; None when a part of the run is a
    Python object no file names (a Gait or Robot made in code).
    """

    def name(x: object) -> str | None:
        if x is None:
            return None
        if isinstance(x, str | Path):
            return str(Path(x).resolve()) if Path(x).is_file() else str(x)
        raise TypeError

    try:
        return {
            "robot": name(spec.robot),
            "params": name(spec.params),
            "gait": name(spec.gait),
            "overrides": {k: v for k, v in vars(spec.overrides).items() if v is not None},
            "duration": spec.duration,
            "mission": name(spec.mission),
            "terrain": name(spec.terrain),
            "control": {
                "mode": spec.control.mode,
                "gain_scale": spec.control.gain_scale,
                "push": None
                if spec.control.push is None
                else [spec.control.push.time, list(spec.control.push.impulse)],
            },
            "drives": name(spec.drives),
            "bus_voltage": spec.bus_voltage,
            "ambient": spec.ambient,
            "ground_friction": spec.ground_friction,
            "record_every": spec.logs.record_every,
        }
    except TypeError:
        return None


def spec_from_inputs(inputs: dict, **changes: object) -> RunSpec:
    """The RunSpec of summary.json ``inputs`` (:func:`rerun_inputs`), with ``changes``."""
    c = inputs.get("control") or {}
    push = c.get("push")
    spec = RunSpec(
        robot=inputs.get("robot"),
        params=inputs.get("params"),
        gait=inputs.get("gait") or "trot",
        overrides=GaitOverrides(**(inputs.get("overrides") or {})),
        duration=inputs.get("duration"),
        mission=inputs.get("mission"),
        terrain=inputs.get("terrain"),
        control=Control(
            mode=c.get("mode"),
            gain_scale=float(c.get("gain_scale", 1.0)),
            push=None if push is None else Push(float(push[0]), tuple(push[1])),
        ),
        drives=inputs.get("drives"),
        bus_voltage=inputs.get("bus_voltage"),
        ambient=inputs.get("ambient"),
        ground_friction=inputs.get("ground_friction"),
        logs=Logs(
            mcap=False,
            rerun=False,
            progress=False,
            record_every=int(inputs.get("record_every", 1)),
        ),
    )
    return replace(spec, **changes)


def simulate(prep: Prepared, on_chunk: Callable[[sim.Record], None] | None = None) -> sim.Record:
    """Simulate a prepared run in memory (no files), chunk by chunk through ``on_chunk``.

    Raises:
      SimulationError: The run diverged or fell.
    """
    return locomotion.run_gait(
        prep.model,
        prep.gait,
        prep.duration,
        prep.robot,
        mode=prep.mode,
        gain_scale=prep.spec.control.gain_scale,
        push=prep.push,
        record_every=prep.spec.logs.record_every,
        on_chunk=on_chunk,
        plan=prep.plan,
        terrain=prep.terrain,
    )


def check_run(gait: Gait, duration: float, record_every: int, timestep: float) -> None:
    """Check that a run of ``gait`` can be simulated and summarised, before anything runs.

    Raises:
      ConfigError: Naming the argument or gait field and its valid range for this model.
    """
    longest = MAX_STEPS * timestep
    start = gait.start_time
    if not (isinstance(duration, int | float) and start < duration <= longest):
        raise ConfigError(
            f"--duration = {duration!r} s; valid range ({start:g}, {longest:g}] s: the gait "
            f"{gait.name!r} starts after settle_time + ramp_time = {start:g} s, and at most "
            f"{MAX_STEPS} steps of {timestep:g} s are held in memory"
        )
    if not (isinstance(record_every, int) and record_every >= 1):
        raise ConfigError(f"--record-every = {record_every!r}; valid: an integer >= 1")
    least = MIN_PHASE_STEPS * timestep
    if gait.period < 2 * least:
        raise ConfigError(
            f"period = {gait.period!r} s; valid range [{2 * least:g}, 10] s with timestep "
            f"{timestep:g} s (stance and swing need {MIN_PHASE_STEPS} steps each)"
        )
    if min(gait.stance_time, gait.swing_time) < least:
        lo, hi = least / gait.period, 1.0 - least / gait.period
        raise ConfigError(
            f"duty_factor = {gait.duty_factor!r} gives a {gait.stance_time:.3g} s stance and a "
            f"{gait.swing_time:.3g} s swing; valid range [{lo:.4g}, {hi:.4g}] for period = "
            f"{gait.period:g} s (at least {MIN_PHASE_STEPS} steps of {timestep:g} s each)"
        )
    nstep = int(round(duration / timestep))
    first = math.ceil(start / timestep - 1e-9)  # first step of the gait proper
    kept = len(range(-(-first // record_every) * record_every, nstep, record_every))
    if kept < 2:
        most = max(1, (nstep - 1 - first) // 2)
        raise ConfigError(
            f"--record-every = {record_every} keeps {kept} sample(s) of the gait in a "
            f"{duration:g} s run; valid range [1, {most}] for this duration"
        )


def _why(mode: str) -> str:
    if mode == "model":
        return "the stride at that speed must fit the legs' reach"
    return "the gait's open-loop foot path must stay inside the legs' workspace"


def stride_reach(gait: Gait, robot: Robot, speed: float) -> None:
    """The model controller's stride at ``speed`` against every leg's reach.

    The controller puts a foot down half a stance ahead of its neutral point and lifts it
    half a stance behind (quadsim.control.model_controller: the lead is the stance and the
    force ramp over two), at the stance height; both ends must be reachable within
    :data:`REACH_MARGIN` of the leg's reach, with every joint inside its range.

    Raises:
      ReachError: Naming the leg and the end out of reach.
    """
    half = (gait.stance_time + gait.control.force_ramp) / 2
    excursion = speed * half
    for leg in robot.legs:
        g = leg.geometry
        nx, ny = g.neutral
        side = math.copysign(1.0, g.offset) if g.offset != 0 else 1.0
        for sign, where in ((1.0, "touchdown"), (-1.0, "lift-off")):
            p = np.array(
                [nx + sign * excursion, ny + side * gait.lateral_offset, -gait.stance_height]
            )
            r = math.hypot(p[0] - nx, gait.stance_height)
            if r > REACH_MARGIN * g.reach:
                raise ReachError(
                    f"leg {leg.name}: at {where} the foot is {excursion:.3f} m from its neutral "
                    f"point, {r:.3f} m from the hip, beyond {REACH_MARGIN:g} of the leg's "
                    f"reach {g.reach:.3f} m"
                )
            q = inverse_kinematics(g, p, knee=gait_mod.knee_of(gait, g))
            for j, v in zip(leg.joints, q, strict=True):
                rng = j.limits.range
                if rng is not None and not rng[0] <= v <= rng[1]:
                    raise ReachError(
                        f"leg {leg.name}: at {where} {j.name} would be at {v:.3f} rad, outside "
                        f"its range [{rng[0]:.3f}, {rng[1]:.3f}] rad"
                    )


def _fits(gait: Gait, robot: Robot, mode: str, speed: float) -> bool:
    try:
        if mode == "model":
            stride_reach(gait, robot, speed)
        else:
            gait_mod.check_reach(gait.with_overrides(speed=speed), robot.geometries)
    except (ReachError, ConfigError):
        return False
    return True


def max_speed(gait: Gait, robot: Robot, mode: str) -> float:
    """The largest speed the gait's stride fits the robot's legs at (bisection) [m/s]."""
    if not _fits(gait, robot, mode, 0.0):
        return 0.0
    lo, hi = 0.0, 0.5
    while _fits(gait, robot, mode, hi) and hi < 64.0:
        lo, hi = hi, 2 * hi
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _fits(gait, robot, mode, mid) else (lo, mid)
    return lo


def _min_period(gait: Gait, robot: Robot, mode: str, speed: float) -> float | None:
    """The longest period at which ``speed`` still fits (the stride shrinks with the period)."""

    def ok(period: float) -> bool:
        g = gait.with_overrides(period=period)
        return _fits(g if mode == "model" else g, robot, mode, speed)

    lo, hi = 1e-3 * gait.period, gait.period
    if not ok(lo):
        return None
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def check_reach(
    gait: Gait, robot: Robot, mode: str, speed: float, overridden: GaitOverrides | None = None
) -> None:
    """The reach check of the control mode; an error names the fix.

    Raises:
      ReachError: The request is out of the legs' reach, with the largest speed and the
        period that would fit.
    """
    try:
        if mode == "model":
            gait_mod.check_stance(gait, robot.geometries)
            stride_reach(gait, robot, speed)
        else:
            gait_mod.check_reach(gait, robot.geometries)
    except ReachError as exc:
        fixes = []
        top = max_speed(gait, robot, mode)
        if top > 0 and overridden is not None and overridden.step_length is not None:
            step = math.floor(top * gait.stance_time * 1000) / 1000
            fixes.append(f"shorten --step-length to <= {step:.3f} m")
        elif top > 0:
            fixes.append(f"lower --speed to <= {math.floor(top * 100) / 100:.2f} m/s")
        period = _min_period(gait, robot, mode, speed) if speed > 0 else None
        if period is not None and period < gait.period:
            fixes.append(
                f"keep --speed {speed:.3g} and shorten --period to <= "
                f"{math.floor(period * 1000) / 1000:.3f} s"
            )
        if not fixes:
            fixes.append("lower the gait's stance_height or step_height")
        g = gait
        fields = f"step_length = {g.step_length:g}, stance_height = {g.stance_height:g}"
        if mode == "servo":
            fields += f", touchdown_x = {g.touchdown_x}, step_height = {g.step_height:g}"
        fields += f", lateral_offset = {g.lateral_offset:g} m, period = {g.period:g} s"
        raise ReachError(
            f"gait {g.name!r} at {speed:.3f} m/s on robot {robot.name!r} ({fields}) leaves "
            f"the legs' workspace ({mode} control: {_why(mode)}): {exc}; " + " or ".join(fixes)
        ) from None
