"""Robot parameters: the single source of truth for the MJCF and the Lagrange model.

Defaults are the paper's Table 1 (Zhang, Zhang & Wang, "Dynamic Analysis and Simulation on
Bionics Quadruped Robot") plus the assumptions listed in ``docs/model.md``. The shipped copy
lives in ``models/quadruped.toml``; :func:`load_params` reads an edited copy.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from quadsim.config import from_mapping, read_toml, spec
from quadsim.errors import ConfigError

LEGS: tuple[str, ...] = ("FL", "FR", "RL", "RR")
"""Leg names: front-left, front-right, rear-left, rear-right."""

JOINT_ROLES: tuple[str, ...] = ("abduction", "hip", "knee")
"""Joint roles of each leg, proximal to distal (the paper's theta_1, theta_2, theta_3)."""

JOINTS: tuple[str, ...] = tuple(f"{leg}_{role}" for leg in LEGS for role in JOINT_ROLES)
"""The twelve joint (and actuator) names in model order."""

GRAVITY = 9.81
"""Gravitational acceleration [m/s^2]."""

REPO_ROOT = Path(__file__).resolve().parent.parent
MODELS_DIR = REPO_ROOT / "models"
DEFAULT_PARAMS_PATH = MODELS_DIR / "quadruped.toml"


def leg_sign(leg: str) -> tuple[int, int]:
    """(fore-aft, lateral) signs of a leg: FL is (+1, +1), RR is (-1, -1)."""
    if leg not in LEGS:
        raise ConfigError(f"unknown leg {leg!r}; valid legs: {', '.join(LEGS)}")
    return (1 if leg[0] == "F" else -1, 1 if leg[1] == "L" else -1)


# Physical bounds keep absurd input (a 1e300 m trunk, a 20 nm foot) from reaching MuJoCo's
# compiler, whose messages do not name our keys.
_POS = spec(0.0, 10.0, lo_open=True)
_NONNEG = spec(0.0, 10.0)
_RADIUS = spec(1e-3, 1.0)
_MASS = spec(0.0, 1e4, lo_open=True)


@dataclass(frozen=True)
class Body:
    """Trunk dimensions."""

    length: float = field(default=0.550, metadata=_POS)
    """Trunk length along the forward axis [m] (Table 1)."""
    width: float = field(default=0.230, metadata=_POS)
    """Trunk width along the lateral axis [m] (Table 1)."""
    height: float = field(default=0.120, metadata=_POS)
    """Trunk thickness [m] (assumption; Table 1 gives only the standing height)."""
    standing_height: float = field(default=0.520, metadata=_POS)
    """Height of the trunk top above the ground, legs straight down [m] (Table 1)."""
    wall_thickness: float = field(default=0.003, metadata=_POS)
    """Wall of the aluminium shell that shapes the trunk's inertia [m] (assumption)."""


@dataclass(frozen=True)
class Leg:
    """Leg geometry, identical for the four legs (mirrored left/right, front/rear)."""

    thigh_length: float = field(default=0.200, metadata=_POS)
    """Hip axis to knee axis [m] (Table 1)."""
    calf_length: float = field(default=0.200, metadata=_POS)
    """Knee axis to foot centre [m] (Table 1)."""
    hip_x: float = field(default=0.225, metadata=_POS)
    """Forward distance from trunk centre to each abduction axis [m] (assumption)."""
    hip_y: float = field(default=0.115, metadata=_NONNEG)
    """Lateral distance from trunk centre to each abduction-axis housing [m] (half width)."""
    abduction_offset: float = field(default=0.060, metadata=_NONNEG)
    """Lateral distance from the abduction housing to the thigh's plane [m] (assumption)."""
    foot_radius: float = field(default=0.020, metadata=_RADIUS)
    """Radius of the spherical foot [m] (assumption)."""
    housing_radius: float = field(default=0.040, metadata=_RADIUS)
    """Radius of the cylindrical side-swing housing [m] (assumption)."""
    thigh_radius: float = field(default=0.020, metadata=_RADIUS)
    """Outer radius of the thigh tube [m] (assumption)."""
    calf_radius: float = field(default=0.015, metadata=_RADIUS)
    """Outer radius of the calf tube [m] (assumption)."""
    tube_wall: float = field(default=0.002, metadata=_POS)
    """Wall thickness of the thigh and calf tubes [m] (assumption)."""


@dataclass(frozen=True)
class Masses:
    """Mass budget [kg]; the parts must add up to ``total`` (Table 1: 25.4 kg)."""

    total: float = field(default=25.4, metadata=_MASS)
    """Robot mass [kg] (Table 1)."""
    trunk: float = field(default=7.0, metadata=_MASS)
    """Trunk frame and covers, including the four abduction motors [kg]."""
    payload: float = field(default=7.52, metadata=spec(0.0, 1e4))
    """Battery and electronics, a solid box at the trunk centre [kg]."""
    housing: float = field(default=1.0, metadata=_MASS)
    """Each side-swing housing with its hip-pitch motor (the paper's m1) [kg]."""
    thigh: float = field(default=1.2, metadata=_MASS)
    """Each thigh, with the knee motor (the paper's m2) [kg]."""
    calf: float = field(default=0.40, metadata=_MASS)
    """Each calf tube (with the foot, the paper's m3) [kg]."""
    foot: float = field(default=0.12, metadata=_MASS)
    """Each foot sphere [kg]."""
    payload_size: tuple[float, ...] = field(
        default=(0.30, 0.15, 0.06), metadata=spec(0.0, lo_open=True, length=3)
    )
    """Full extents of the payload box (x, y, z) [m]."""

    @property
    def leg(self) -> float:
        """Mass of one leg [kg]."""
        return self.housing + self.thigh + self.calf + self.foot

    @property
    def parts_sum(self) -> float:
        """Sum of the budgeted parts [kg]."""
        return self.trunk + self.payload + len(LEGS) * self.leg


@dataclass(frozen=True)
class Ranges:
    """Joint ranges [rad]; zero is the leg straight down, signs by the right-hand rule."""

    abduction: tuple[float, ...] = field(default=(-0.8, 0.8), metadata=spec(-3.2, 3.2, length=2))
    """Side swing about the forward (+x) axis [rad]."""
    hip: tuple[float, ...] = field(default=(-2.0, 2.0), metadata=spec(-3.2, 3.2, length=2))
    """Hip about the lateral (+y) axis; negative swings the foot forward [rad]."""
    knee: tuple[float, ...] = field(default=(-2.7, 0.1), metadata=spec(-3.2, 3.2, length=2))
    """Knee about +y; negative flexes with the knee pointing backward [rad]. The small
    positive margin keeps the straight (singular) knee off the joint stop."""


@dataclass(frozen=True)
class Servo:
    """Position servos standing in for ADAMS motion drivers."""

    frequency_hz: float = field(default=5.0, metadata=spec(0.0, 500.0, lo_open=True))
    """Closed-loop natural frequency of each joint on its distal inertia [Hz]."""
    damping_ratio: float = field(default=0.5, metadata=spec(0.0, 10.0, lo_open=True))
    """Damping ratio of each servo loop [-]."""
    torque_limit: tuple[float, ...] = field(
        default=(200.0, 200.0, 200.0), metadata=spec(0.0, lo_open=True, length=3)
    )
    """Force range (abduction, hip, knee) [N m]: a safety bound far above the expected
    envelope, so that the simulation reveals the torques instead of clipping them."""
    max_speed: float = field(default=30.0, metadata=spec(0.0, 1000.0, lo_open=True))
    """Drive speed limit [rad/s]; the servos' velocity feed-forward is clipped to it."""
    rotor_inertia: tuple[float, ...] = field(
        default=(0.0, 0.0, 0.0), metadata=spec(0.0, 10.0, length=3)
    )
    """Reflected rotor inertia of the drives (abduction, hip, knee), J_rotor x ratio^2, as
    MuJoCo joint armature [kg m^2]; 0: no rotor in the run, and the drive sizing adds each
    candidate's (docs/drives.md). With a rotor the logged torque is the drive's, rotor
    acceleration included."""


@dataclass(frozen=True)
class Contact:
    """Materials and contact settings; values come from ``models/materials.toml``."""

    body_material: str = "aluminium_6061"
    """Material of every robot part (the paper: aluminium)."""
    ground_material: str = "structural_steel"
    """Material of the ground plane (the paper: a steel plane)."""
    friction: str = field(default="static", metadata=spec(choices=("static", "kinetic")))
    """Which coefficient of the pair becomes MuJoCo's single sliding friction."""
    feet_in_support: int = field(default=2, metadata=spec(1, 4))
    """Feet sharing the weight when the contact stiffness is linearised (trot: 2)."""
    max_frequency: float = field(default=200.0, metadata=spec(1.0, 1e5))
    """Cap on the contact's natural frequency [rad/s]; the Hertz stiffness of aluminium on
    steel (about 1700 rad/s) makes the robot chatter at any practical step (docs/model.md)."""
    solimp_dmax: float = field(default=0.95, metadata=spec(0.0, 1.0, lo_open=True, hi_open=True))
    """Constraint impedance of MuJoCo's soft contact (constant, dmin = dmax) [-]."""


@dataclass(frozen=True)
class SimOptions:
    """MuJoCo solver options written into the MJCF ``<option>``."""

    timestep: float = field(default=0.0005, metadata=spec(1e-5, 0.01))
    """Integration step [s]."""
    integrator: str = field(
        default="Euler", metadata=spec(choices=("Euler", "RK4", "implicit", "implicitfast"))
    )
    """MuJoCo integrator. With ``consistent_damping`` it must be Euler, which then integrates
    the servo damping implicitly through the joints' armature."""
    consistent_damping: bool = True
    """Integrate the servos' damping implicitly in a way MuJoCo's contact solver sees too: the
    Euler integrator with a joint armature of timestep x kv on every servoed joint, so that
    (M + dt Kv) qacc = f(q, v) + J^T f_c is implicitfast's damping step with the contact
    impulse sized for the same matrix. With ``implicitfast`` MuJoCo solves the contacts
    against the bare M (MuJoCo issue #3443): a landing foot then weighs 0.54 instead of
    1.27 kg and the peaks at 0.5 ms are 28% below the small-step limit instead of 10%
    (docs/performance.md). The armature is numerical (it vanishes with dt): the Lagrange
    model and the logged torques leave it out."""
    cone: str = field(default="elliptic", metadata=spec(choices=("pyramidal", "elliptic")))
    """Friction cone; elliptic is the Coulomb cone itself."""
    iterations: int = field(default=50, metadata=spec(1, 1000))
    """Newton solver iterations [-]."""
    ls_iterations: int = field(default=20, metadata=spec(1, 1000))
    """Line-search iterations [-]."""


@dataclass(frozen=True)
class RobotParams:
    """Everything needed to build the virtual prototype."""

    body: Body = field(default_factory=Body)
    """Trunk dimensions."""
    leg: Leg = field(default_factory=Leg)
    """Leg geometry."""
    mass: Masses = field(default_factory=Masses)
    """Mass budget."""
    ranges: Ranges = field(default_factory=Ranges)
    """Joint ranges."""
    servo: Servo = field(default_factory=Servo)
    """Position servos."""
    contact: Contact = field(default_factory=Contact)
    """Materials and contact."""
    sim: SimOptions = field(default_factory=SimOptions)
    """Solver options."""
    meshes: dict[str, str] = field(default_factory=dict)
    """Optional user STL per link ('trunk', 'housing', 'thigh', 'calf'); the mesh is scaled to
    the budgeted mass and gives the link's inertia and visual shape."""

    def __post_init__(self) -> None:
        validate(self)

    # Derived values, all computed from the physical inputs above.
    @property
    def trunk_centre_height(self) -> float:
        """Height of the trunk's geometric centre when standing [m] (Table 1 height)."""
        return self.body.standing_height - self.body.height / 2

    @property
    def hip_z(self) -> float:
        """Height of the abduction/hip axes relative to the trunk centre [m].

        Standing with straight legs, the hip axis sits at foot radius + thigh + calf above the
        ground, and the trunk top at Table 1's standing height.
        """
        leg = self.leg
        return leg.foot_radius + leg.thigh_length + leg.calf_length - self.trunk_centre_height

    @property
    def weight(self) -> float:
        """Robot weight [N]."""
        return self.mass.total * GRAVITY

    def replace(self, **changes: Any) -> RobotParams:
        """A copy with whole sections replaced, e.g. ``p.replace(mass=...)``."""
        return replace(self, **changes)


_MESH_LINKS = ("trunk", "housing", "thigh", "calf")


def validate(p: RobotParams) -> None:
    """Check relations between fields that single-field ranges cannot express.

    Raises:
      ConfigError: Naming the offending key and the valid range.
    """
    if p.sim.consistent_damping and p.sim.integrator != "Euler":
        raise ConfigError(
            f"sim.integrator = {p.sim.integrator!r} with sim.consistent_damping = true; valid: "
            "'Euler' (the armature makes it implicit in the servo damping), or set "
            "sim.consistent_damping = false to use another integrator"
        )
    m = p.mass
    if abs(m.parts_sum - m.total) > 1e-6:
        raise ConfigError(
            f"mass: parts sum to {m.parts_sum:.6f} kg but mass.total = {m.total} kg; "
            "trunk + payload + 4 x (housing + thigh + calf + foot) must equal total"
        )
    b, leg = p.body, p.leg
    if 2 * b.wall_thickness >= min(b.length, b.width, b.height):
        raise ConfigError(
            f"body.wall_thickness = {b.wall_thickness} m; valid range "
            f"(0, {min(b.length, b.width, b.height) / 2:g}) for this trunk"
        )
    for name, r in (("thigh_radius", leg.thigh_radius), ("calf_radius", leg.calf_radius)):
        if leg.tube_wall >= r:
            raise ConfigError(f"leg.tube_wall = {leg.tube_wall} m must be < leg.{name} = {r} m")
    if abs(p.hip_z) > b.height / 2:
        reach = leg.foot_radius + leg.thigh_length + leg.calf_length
        raise ConfigError(
            f"body.standing_height = {b.standing_height} m puts the hip axes {p.hip_z:+.3f} m "
            f"from the trunk centre, outside the trunk; with these legs the valid range is "
            f"[{reach:g}, {reach + b.height:g}] m"
        )
    if leg.hip_x > b.length / 2:
        raise ConfigError(f"leg.hip_x = {leg.hip_x} m; valid range (0, {b.length / 2:g}] m")
    payload = m.payload_size
    if any(
        s > d - 2 * b.wall_thickness
        for s, d in zip(payload, (b.length, b.width, b.height), strict=True)
    ):
        raise ConfigError(
            f"mass.payload_size = {list(payload)} m does not fit inside the trunk shell "
            f"({b.length:g} x {b.width:g} x {b.height:g} m minus walls)"
        )
    for role in JOINT_ROLES:
        lo, hi = getattr(p.ranges, role)
        if not lo < 0.0 < hi:
            raise ConfigError(
                f"ranges.{role} = [{lo}, {hi}] must contain the zero (home) position: lo < 0 < hi"
            )
    unknown = sorted(set(p.meshes) - set(_MESH_LINKS))
    if unknown:
        raise ConfigError(
            f"meshes.{unknown[0]}: unknown link; valid links: {', '.join(_MESH_LINKS)}"
        )


def params_from_dict(table: dict[str, Any]) -> RobotParams:
    """Build validated parameters from a parsed TOML document."""
    table = dict(table)
    meshes = table.pop("meshes", {})
    if not isinstance(meshes, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in meshes.items()
    ):
        raise ConfigError("meshes must be a table of link = 'path/to/file.stl'")
    sections = from_mapping(_Sections, table)
    return RobotParams(
        **{name: getattr(sections, name) for name in _SECTION_NAMES}, meshes=dict(meshes)
    )


@dataclass(frozen=True)
class _Sections:
    body: Body = field(default_factory=Body)
    leg: Leg = field(default_factory=Leg)
    mass: Masses = field(default_factory=Masses)
    ranges: Ranges = field(default_factory=Ranges)
    servo: Servo = field(default_factory=Servo)
    contact: Contact = field(default_factory=Contact)
    sim: SimOptions = field(default_factory=SimOptions)


_SECTION_NAMES = ("body", "leg", "mass", "ranges", "servo", "contact", "sim")


def load_params(path: str | Path | None = None) -> RobotParams:
    """Load robot parameters from a TOML file (default: ``models/quadruped.toml``).

    Relative mesh paths are resolved against the file's folder.

    Raises:
      ConfigError: For any invalid key or value; the message names it.
    """
    path = Path(path) if path is not None else DEFAULT_PARAMS_PATH
    table = read_toml(path)
    try:
        params = params_from_dict(table)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    meshes = {k: str((path.parent / v).resolve()) for k, v in params.meshes.items()}
    return replace(params, meshes=meshes) if meshes else params
