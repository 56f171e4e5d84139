"""Motor and reducer selection from simulated joint loads (the paper's stated purpose).

The paper's simulation is meant to "provide the basis for the selection of drive motor and
reducer". This module closes that loop:

1. :func:`load_catalogue` reads ``models/drives.toml``: real motors, integrated actuators and
   reducers with datasheet figures and their sources.
2. :func:`load_requirements` turns a run directory (``summary.json`` plus the MCAP time series)
   or a sweep results JSON (worst case over the ok variants) into a per-joint
   :class:`Requirement`: peak torque, RMS torque, peak speed, peak mechanical power and the
   torque-speed operating points.
3. :func:`size_drives` picks, per joint and per role (abduction/hip/knee over all four legs),
   the lightest drive that covers the requirement with safety factors:

   * continuous torque >= SF x RMS torque (RMS is the thermal proxy of a duty cycle);
   * peak torque >= SF x peak torque;
   * maximum speed >= SF_speed x peak speed;
   * maximum mechanical power of the envelope >= SF x SF_speed x peak power;
   * every operating point (SF_speed |w|, SF |tau|) under the torque-speed envelope.

   The torque is the one the drive's motor must produce, referred to the joint: the simulated
   (rigid-body) joint torque plus the torque that accelerates the drive's own rotating parts,
   tau_total(t) = tau(t) + J_refl qdd(t) with J_refl = (J_rotor + J_reducer_input) N^2, added
   sample by sample with its sign (:func:`with_inertia`); qdd is the central difference of the
   logged joint velocity (:func:`joint_acceleration`). The requirement therefore depends on the
   drive: a 64:1 actuator sees a much larger torque than a 9:1 one at the same joint. A drive
   whose datasheet prints no inertia is evaluated without the term (a lower bound) and flagged;
   a sweep JSON has no time series, so there the term cannot be included at all.

   A run that simulated a rotor (``servo.rotor_inertia``, summary key ``rotor_inertia_kgm2``)
   logged tau(t) with J_run qdd(t) already in it, so a candidate adds only the part the run did
   not simulate: tau_total(t) = tau(t) + (J_refl - J_run) qdd(t), negative for a drive lighter
   than the simulated rotor. The correction is first-order (the motion stays the run's); where
   J_refl and J_run differ by more than :data:`ROTOR_MISMATCH` of the larger the report says so,
   because the rotor also changes the impacts.

   The envelope is the usual first approximation: torque falls linearly from the peak torque at
   zero speed to zero at the maximum (no-load) speed, capped by the reducer's peak torque and
   cut at the reducer's maximum input speed. A drive is a motor with a built-in reducer
   (integrated actuator) or a bare motor plus a reducer: output torque = motor torque x ratio x
   efficiency (then capped by the reducer's rating), output speed = motor speed / ratio.

A joint that nothing covers is reported as uncovered with the closest candidate and each
shortfall; it is never dropped.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from quadsim.config import check_number, describe_range, from_mapping, read_toml, spec
from quadsim.errors import ConfigError, QuadsimError
from quadsim.params import JOINT_ROLES, JOINTS, LEGS, MODELS_DIR

DEFAULT_CATALOGUE_PATH = MODELS_DIR / "drives.toml"

DEFAULT_SAFETY_FACTOR = 1.5
"""Safety factor on torque [-]: covers model error (rigid contact, open-loop gait), payload and
terrain the default trot does not see, and the spread of datasheet ratings."""

DEFAULT_SPEED_FACTOR = 1.2
"""Safety factor on speed [-]: speed follows the commanded gait closely, so it needs less margin
than torque; 1.2 leaves room for a faster gait and for the bus sagging below its rating."""

FACTOR_SPEC = spec(1.0, 10.0)
"""Valid range of both safety factors: below 1 is not a safety factor."""

RPM = 2.0 * math.pi / 60.0
"""One revolution per minute in rad/s (datasheets print rpm)."""

ENVELOPE_MODEL = (
    "linear droop: torque falls from the peak torque at zero speed to zero at the maximum "
    "speed, capped by the reducer peak torque and cut at the reducer's maximum input speed"
)

INERTIA_MODEL = (
    "tau_total(t) = tau(t) + J_refl qdd(t) sample by sample, J_refl = (J_rotor + "
    "J_reducer_input) x ratio^2, qdd = central difference of the logged joint velocity"
)

ROTOR_MISMATCH = 0.2
"""Relative difference abs(J_refl - J_run) / max(J_refl, J_run) [-] above which the report notes
that a candidate's inertia is far from the rotor the run simulated: the first-order correction
(J_refl - J_run) qdd keeps the run's motion, but a different rotor changes the impacts."""

SIMULATED_INERTIA_SPEC = spec(0.0, 10.0)
"""Valid range of a run's simulated rotor inertia [kg m^2], that of ``servo.rotor_inertia``."""

_POS = spec(0.0, 1e4, lo_open=True)
_INERTIA = spec(0.0, 1.0, lo_open=True)  # [kg m^2]: a robot-joint rotor is ~1e-5 to 1e-3
_TOL = 1e-9  # relative slack so a requirement exactly at a rating counts as covered


# --------------------------------------------------------------------------- catalogue


@dataclass(frozen=True)
class Motor:
    """A motor or an integrated actuator as its datasheet prints it."""

    name: str
    """Product name."""
    kind: str = field(metadata=spec(choices=("integrated", "bare")))
    """``integrated``: built-in reducer, figures at its output; ``bare``: needs a reducer."""
    mass_kg: float = field(metadata=spec(0.0, 50.0, lo_open=True))
    """Mass [kg]."""
    continuous_torque_nm: float = field(metadata=_POS)
    """Rated (continuous) torque [N m]."""
    peak_torque_nm: float = field(metadata=_POS)
    """Peak torque at zero speed [N m]."""
    max_speed_radps: float = field(metadata=_POS)
    """No-load (or maximum) speed [rad/s]; the envelope reaches zero torque there."""
    source: str
    """Datasheet or product page the figures come from."""
    ratio: float = field(default=1.0, metadata=spec(1.0, 1000.0))
    """Built-in reduction ratio of an integrated actuator [-], for information only."""
    allowed_ratios: tuple[float, ...] = field(default=(), metadata=spec(1.0, 1000.0))
    """Reducer ratios allowed with a bare motor [-]; empty: every catalogue reducer."""
    voltage_v: float | None = field(default=None, metadata=spec(0.0, 1000.0, lo_open=True))
    """Bus voltage the speed figure belongs to [V]."""
    rotor_inertia: float | None = field(default=None, metadata=_INERTIA)
    """Moment of inertia of the rotor about its axis, at the motor (before any reduction)
    [kg m^2]; reflected to the joint with ratio^2 (an integrated actuator's built-in ratio, or
    the reducer's). None: not printed in the source, the inertia term is left out and the drive
    is flagged ``inertia unknown``."""
    note: str = ""
    """Caveats about the figures."""


@dataclass(frozen=True)
class Reducer:
    """One gear unit at one ratio as its datasheet prints it."""

    name: str
    """Product name."""
    ratio: float = field(metadata=spec(1.0, 1000.0))
    """Reduction ratio, input speed / output speed [-]."""
    efficiency: float = field(metadata=spec(0.0, 1.0, lo_open=True))
    """Efficiency at rated load [-]."""
    rated_torque_nm: float = field(metadata=_POS)
    """Rated (nominal) output torque [N m]."""
    peak_torque_nm: float = field(metadata=_POS)
    """Repeatable peak output torque (maximum acceleration torque) [N m]."""
    max_input_speed_radps: float = field(metadata=_POS)
    """Maximum input speed [rad/s]."""
    mass_kg: float = field(metadata=spec(0.0, 50.0, lo_open=True))
    """Mass [kg]."""
    source: str
    """Datasheet or product page the figures come from."""
    input_inertia: float | None = field(default=None, metadata=_INERTIA)
    """Mass moment of inertia referred to the input shaft (datasheet J1) [kg m^2]; reflected to
    the output with ratio^2. None: not printed, the drive is flagged ``inertia unknown``."""
    note: str = ""
    """Caveats about the figures."""


@dataclass(frozen=True)
class Drive:
    """One candidate for a joint: an integrated actuator, or a bare motor plus a reducer.

    All figures are at the joint (reducer output).
    """

    id: str
    """``motor_id`` or ``motor_id+reducer_id``."""
    label: str
    """Human-readable product(s)."""
    motor_id: str
    """Catalogue id of the motor."""
    reducer_id: str | None
    """Catalogue id of the reducer, None for an integrated actuator."""
    ratio: float
    """Overall reduction ratio [-] (the built-in one for an integrated actuator)."""
    mass_kg: float
    """Motor (+ reducer) mass [kg]."""
    continuous_torque_nm: float
    """Continuous output torque [N m]."""
    peak_torque_nm: float
    """Peak output torque at zero speed [N m]."""
    max_speed_radps: float
    """Highest output speed with torque left [rad/s]."""
    droop_torque_nm: float
    """Envelope intercept at zero speed before the reducer cap [N m]."""
    droop_speed_radps: float
    """Envelope zero-torque speed, the motor's maximum speed at the output [rad/s]."""
    torque_cap_nm: float
    """Reducer peak torque capping the envelope [N m] (inf for an integrated actuator)."""
    reflected_inertia_kgm2: float
    """(J_rotor + J_reducer_input) x ratio^2, the drive's own inertia seen at the joint
    [kg m^2]; only the known parts when ``inertia_missing`` is not empty."""
    inertia_missing: tuple[str, ...]
    """The parts whose inertia the sources do not print (``motor rotor``, ``reducer input``);
    empty when ``reflected_inertia_kgm2`` is complete."""

    @property
    def inertia_known(self) -> bool:
        """True when every part's inertia is in the catalogue."""
        return not self.inertia_missing

    def available_torque(self, speed: np.ndarray | float) -> np.ndarray:
        """Envelope torque at output speed ``speed`` [rad/s], any sign -> [N m] >= 0."""
        w = np.abs(np.asarray(speed, dtype=float))
        droop = self.droop_torque_nm * (1.0 - w / self.droop_speed_radps)
        tau = np.minimum(self.torque_cap_nm, droop)
        return np.where(w <= self.max_speed_radps, np.maximum(tau, 0.0), 0.0)

    def max_power_w(self) -> float:
        """Largest tau x w on the envelope [W].

        tau(w) w is linear under the cap and a concave parabola under the droop, so its maximum
        lies at the cap's end, at half the droop speed, or at the speed cut.
        """
        knee = self.droop_speed_radps * (1.0 - self.torque_cap_nm / self.droop_torque_nm)
        cands = [max(knee, 0.0), 0.5 * self.droop_speed_radps, self.max_speed_radps]
        w = np.clip(np.array(cands), 0.0, self.max_speed_radps)
        return float(np.max(self.available_torque(w) * w))


@dataclass(frozen=True)
class Catalogue:
    """Motors, integrated actuators and reducers loaded from ``models/drives.toml``."""

    motors: dict[str, Motor]
    """Motors and integrated actuators by id."""
    reducers: dict[str, Reducer]
    """Reducers by id."""
    path: str = ""
    """File the catalogue was read from."""

    def drives(self) -> list[Drive]:
        """Every candidate: each integrated actuator, each allowed bare motor + reducer."""
        out: list[Drive] = []
        for mid, m in self.motors.items():
            if m.kind == "integrated":
                out.append(
                    Drive(
                        id=mid,
                        label=m.name,
                        motor_id=mid,
                        reducer_id=None,
                        ratio=m.ratio,
                        mass_kg=m.mass_kg,
                        continuous_torque_nm=m.continuous_torque_nm,
                        peak_torque_nm=m.peak_torque_nm,
                        max_speed_radps=m.max_speed_radps,
                        droop_torque_nm=m.peak_torque_nm,
                        droop_speed_radps=m.max_speed_radps,
                        torque_cap_nm=math.inf,
                        reflected_inertia_kgm2=(m.rotor_inertia or 0.0) * m.ratio**2,
                        inertia_missing=() if m.rotor_inertia is not None else ("motor rotor",),
                    )
                )
                continue
            for rid, r in self.reducers.items():
                if m.allowed_ratios and not any(
                    math.isclose(r.ratio, a, rel_tol=1e-6) for a in m.allowed_ratios
                ):
                    continue
                gain = r.ratio * r.efficiency  # output torque per motor torque
                droop_speed = m.max_speed_radps / r.ratio
                missing = tuple(
                    part
                    for part, j in (
                        ("motor rotor", m.rotor_inertia),
                        ("reducer input", r.input_inertia),
                    )
                    if j is None
                )
                inertia = ((m.rotor_inertia or 0.0) + (r.input_inertia or 0.0)) * r.ratio**2
                out.append(
                    Drive(
                        id=f"{mid}+{rid}",
                        label=f"{m.name} + {r.name}",
                        motor_id=mid,
                        reducer_id=rid,
                        ratio=r.ratio,
                        mass_kg=m.mass_kg + r.mass_kg,
                        continuous_torque_nm=min(m.continuous_torque_nm * gain, r.rated_torque_nm),
                        peak_torque_nm=min(m.peak_torque_nm * gain, r.peak_torque_nm),
                        max_speed_radps=min(droop_speed, r.max_input_speed_radps / r.ratio),
                        droop_torque_nm=m.peak_torque_nm * gain,
                        droop_speed_radps=droop_speed,
                        torque_cap_nm=r.peak_torque_nm,
                        reflected_inertia_kgm2=inertia,
                        inertia_missing=missing,
                    )
                )
        return out

    def source_of(self, drive: Drive) -> str:
        """The datasheet sources behind a drive, motor first."""
        parts = [self.motors[drive.motor_id].source]
        if drive.reducer_id is not None:
            parts.append(self.reducers[drive.reducer_id].source)
        return " | ".join(parts)


def load_catalogue(path: str | Path | None = None) -> Catalogue:
    """Read and validate a drive catalogue (default: ``models/drives.toml``).

    Raises:
      ConfigError: A key is unknown, a field is missing or out of range (the message names the
        entry, the field and the valid range), a source is empty, or the figures contradict
        each other (peak below continuous, allowed ratios on an integrated actuator).
    """
    path = Path(path) if path is not None else DEFAULT_CATALOGUE_PATH
    doc: dict[str, Any] = read_toml(path)
    try:
        unknown = sorted(set(doc) - {"motors", "reducers"})
        if unknown:
            raise ConfigError(f"unknown key {unknown[0]!r}; valid keys: motors, reducers")
        motors = {
            mid: from_mapping(Motor, _table(t, f"motors.{mid}"), prefix=f"motors.{mid}")
            for mid, t in _table(doc.get("motors", {}), "motors").items()
        }
        reducers = {
            rid: from_mapping(Reducer, _table(t, f"reducers.{rid}"), prefix=f"reducers.{rid}")
            for rid, t in _table(doc.get("reducers", {}), "reducers").items()
        }
        for mid, m in motors.items():
            key = f"motors.{mid}"
            _check_source(m.source, key)
            if m.peak_torque_nm < m.continuous_torque_nm:
                raise ConfigError(
                    f"{key}.peak_torque_nm = {m.peak_torque_nm} is below continuous_torque_nm = "
                    f"{m.continuous_torque_nm}; valid: peak >= continuous"
                )
            if m.kind == "integrated" and m.allowed_ratios:
                raise ConfigError(
                    f"{key}.allowed_ratios is set on an integrated actuator; valid only with "
                    "kind = 'bare' (an integrated actuator's figures are already at its output)"
                )
            raw = doc["motors"][mid]
            if m.kind == "integrated" and m.rotor_inertia is not None and "ratio" not in raw:
                raise ConfigError(
                    f"{key}.ratio is missing; it is required with rotor_inertia on an integrated "
                    "actuator (the rotor inertia is reflected to the joint with ratio^2)"
                )
        for rid, r in reducers.items():
            key = f"reducers.{rid}"
            _check_source(r.source, key)
            if r.peak_torque_nm < r.rated_torque_nm:
                raise ConfigError(
                    f"{key}.peak_torque_nm = {r.peak_torque_nm} is below rated_torque_nm = "
                    f"{r.rated_torque_nm}; valid: peak >= rated"
                )
        if not motors:
            raise ConfigError("no [motors] entries; the catalogue needs at least one")
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return Catalogue(motors, reducers, str(path))


def _table(value: Any, key: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ConfigError(f"{key} must be a table, got {type(value).__name__}")
    return value


def _check_source(source: str, key: str) -> None:
    if not source.strip():
        raise ConfigError(f"{key}.source is empty; valid: the datasheet or product page")


# ------------------------------------------------------------------------ requirements


@dataclass(frozen=True)
class JointSeries:
    """One joint's logged time series over the sizing window, for the inertia term."""

    time: np.ndarray
    """Sample times [s], shape (N,)."""
    speed: np.ndarray
    """Joint velocity qdot [rad/s], shape (N,)."""
    torque: np.ndarray
    """Simulated joint torque tau [N m], shape (N,): rigid-body, or with the run's rotor
    J_run qdd in it when the run simulated one (``Requirement.simulated_inertia_kgm2``)."""
    accel: np.ndarray
    """Joint acceleration qdd [rad/s^2], shape (N,): :func:`joint_acceleration` of the whole
    log, then cut to the window (so the window's first and last samples are central too)."""
    step_accel: np.ndarray | None = None
    """Forward difference (v[k+1] - v[k]) / dt [rad/s^2], shape (N,): the acceleration the
    simulation applied at sample k (Euler), so the one its rotor's J_run qdd share was made
    with, exactly when every step is logged; None: taken as ``accel``."""


@dataclass(frozen=True)
class Requirement:
    """What one joint (or one role over all legs) asks of its drive, measured, no factors.

    As read from a run, the torques are the simulated ones, which include the rotor the run
    simulated (``reflected_inertia_kgm2`` = ``simulated_inertia_kgm2`` = J_run, 0 for a
    rigid-body run); a requirement made by :func:`with_inertia` holds tau + (J - J_run) qdd for
    one drive's J instead, i.e. the torques with that drive's inertia in place of J_run.
    """

    name: str
    """Joint name (``FL_hip``) or role (``hip``)."""
    peak_torque_nm: float
    """max |tau| over the steady gait [N m]."""
    rms_torque_nm: float
    """RMS of tau over the steady gait [N m]."""
    peak_speed_radps: float
    """max |qdot| [rad/s]."""
    peak_power_w: float
    """max |tau qdot| [W]."""
    operating_points: tuple[tuple[float, float], ...] = ()
    """Pareto front of (|qdot| [rad/s], |tau| [N m]) samples: every sample is at or below one
    of them in both speed and torque, so checking these against a non-increasing envelope is
    exactly checking every sample. Empty when no time series was available."""
    samples: int = 0
    """Number of time samples behind ``operating_points``."""
    worst_case_from: tuple[tuple[str, str], ...] = ()
    """For a sweep or a role: (quantity, variant or joint) that set each worst case."""
    reflected_inertia_kgm2: float = 0.0
    """The drive inertia J at the joint the torques include [kg m^2]; 0: rigid-body torques.
    For a role, the largest of its members' (they share one unless a run's file says
    otherwise)."""
    simulated_inertia_kgm2: float = 0.0
    """The rotor inertia J_run the run simulated at this joint [kg m^2] (summary.json
    ``rotor_inertia_kgm2``): the logged torques in ``series`` include J_run qdd, so
    :func:`with_inertia` adds only (J - J_run) qdd. 0: a rigid-body run, a run from before the
    key existed, or a sweep. For a role, the largest of its members'."""
    peak_sample: PeakSample | None = None
    """Where the peak torque came from, when it was computed from a time series."""
    series: JointSeries | None = field(default=None, compare=False, repr=False)
    """The joint's time series (run with an MCAP); None for a sweep or a role."""
    members: tuple[Requirement, ...] = field(default=(), compare=False, repr=False)
    """For a role: the joints' requirements it is the worst case of."""

    def __post_init__(self) -> None:
        j = self.simulated_inertia_kgm2
        if not (math.isfinite(j) and j >= 0.0):
            raise ConfigError(
                f"{self.name}: simulated_inertia_kgm2 = {j!r}; valid range [0, inf) kg m^2"
            )

    @property
    def has_series(self) -> bool:
        """True when the inertia term can be computed (a joint's series, or every member's)."""
        if self.members:
            return all(m.has_series for m in self.members)
        return self.series is not None


@dataclass(frozen=True)
class PeakSample:
    """The sample that set a requirement's peak torque, split into its two terms."""

    joint: str
    """Joint the sample belongs to."""
    time_s: float
    """Sample time [s]."""
    rigid_nm: float
    """Rigid-body torque at that sample [N m], signed: the simulated tau, less J_run qdd when
    the run simulated a rotor."""
    inertia_nm: float
    """Reflected-inertia torque J qdd at that sample [N m], signed, with the J the requirement
    is for (so ``rigid_nm + inertia_nm`` is the total)."""
    accel_radps2: float
    """Joint acceleration qdd at that sample [rad/s^2]."""


@dataclass(frozen=True)
class FailedVariant:
    """A sweep variant that did not produce loads."""

    name: str
    """Variant name or index."""
    reason: str
    """What the sweep recorded about the failure."""


@dataclass(frozen=True)
class RequirementSet:
    """The per-joint requirements of one run or one sweep."""

    requirements: tuple[Requirement, ...]
    """One per joint, in :data:`quadsim.params.JOINTS` order."""
    source: str
    """Where they came from, for the report."""
    kind: str
    """``run`` or ``sweep``."""
    ok_variants: int = 1
    """Variants whose loads were used."""
    failed_variants: tuple[FailedVariant, ...] = ()
    """Variants that failed (sweep only); reported, not sized."""
    phases: tuple[tuple[str, float, float], ...] = ()
    """The run's named phases (name, start, end) [s], to say where each peak happened."""
    window: str = "steady"
    """What the requirements cover: 'whole' (every sample of the run) or 'steady'."""

    def phase_at(self, t: float) -> str:
        """The name of the phase that holds time ``t``, or '' when the run named none."""
        for name, a, b in self.phases:
            if a <= t < b or (t == b and b == self.phases[-1][2]):
                return name
        return ""


_SUMMARY_FIELDS = {
    "peak_Nm": "peak_torque_nm",
    "rms_Nm": "rms_torque_nm",
    "peak_speed_radps": "peak_speed_radps",
    "peak_power_W": "peak_power_w",
}


def _joint_figures(joints: Any, where: str) -> dict[str, dict[str, float]]:
    """Validate a summary-style ``joints`` mapping and return the four figures per joint."""
    if not isinstance(joints, Mapping):
        raise ConfigError(f"{where}: 'joints' must be a mapping of the 12 joints")
    missing = [j for j in JOINTS if j not in joints]
    if missing:
        raise ConfigError(
            f"{where}: joint {missing[0]!r} missing; valid joints: {', '.join(JOINTS)}"
        )
    out: dict[str, dict[str, float]] = {}
    for j in JOINTS:
        entry = joints[j]
        if not isinstance(entry, Mapping):
            raise ConfigError(f"{where}: joints.{j} must be a mapping")
        figs = {}
        for key, attr in _SUMMARY_FIELDS.items():
            value = entry.get(key)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"{where}: joints.{j}.{key} = {value!r}; must be a number >= 0")
            check_number(float(value), f"{where}: joints.{j}.{key}", spec(0.0))
            figs[attr] = float(value)
        out[j] = figs
    return out


def pareto_front(speed: np.ndarray, torque: np.ndarray) -> tuple[tuple[float, float], ...]:
    """Samples not dominated in both |speed| and |torque|, by decreasing speed.

    Args:
      speed: Speeds [rad/s], shape (N,).
      torque: Torques [N m], shape (N,).

    Returns:
      ((|w|, |tau|), ...): for every sample some returned point has w' >= |w| and
      tau' >= |tau|.
    """
    w = np.abs(np.asarray(speed, dtype=float))
    t = np.abs(np.asarray(torque, dtype=float))
    order = np.lexsort((-t, -w))  # fastest first, highest torque first among equal speeds
    ws, ts = w[order], t[order]
    # A sample is on the front when its torque beats every faster (or earlier-sorted) one.
    before = np.concatenate(([-1.0], np.maximum.accumulate(ts)[:-1])) if ts.size else ts
    keep = ts > before
    return tuple(zip(ws[keep].tolist(), ts[keep].tolist(), strict=True))


def joint_acceleration(time: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """Joint accelerations from logged velocities by central differences.

    qdd[i] = (v[i+1] - v[i-1]) / (t[i+1] - t[i-1]) inside, one-sided differences at the two
    ends. At the 0.5 ms log step its error on a smooth signal is (w dt)^2 / 6 relative, i.e.
    1e-5 at a 2 Hz gait harmonic. A velocity jump within one step (a touchdown impact or a
    setpoint discontinuity) shows as a spike of height dv / (2 dt) spread over two samples.

    Args:
      time: Sample times [s], shape (N,), strictly increasing, N >= 2.
      velocity: Velocities [rad/s], shape (N,) or (N, k).

    Returns:
      Accelerations [rad/s^2], the shape of ``velocity``.

    Raises:
      ConfigError: Fewer than 2 samples, or times not strictly increasing.
    """
    t = np.asarray(time, dtype=float)
    v = np.asarray(velocity, dtype=float)
    if t.ndim != 1 or t.size < 2 or v.shape[0] != t.size:
        raise ConfigError(
            f"joint acceleration needs >= 2 samples with one time each (got {t.size} times, "
            f"velocity shape {v.shape})"
        )
    dt = np.diff(t)
    if not np.all(dt > 0.0):
        k = int(np.argmax(dt <= 0.0))
        raise ConfigError(
            f"joint acceleration: sample times must increase strictly; t[{k + 1}] = "
            f"{t[k + 1]!r} after t[{k}] = {t[k]!r}"
        )
    shape = (-1,) + (1,) * (v.ndim - 1)
    a = np.empty_like(v)
    a[1:-1] = (v[2:] - v[:-2]) / (t[2:] - t[:-2]).reshape(shape)
    a[0] = (v[1] - v[0]) / dt[0]
    a[-1] = (v[-1] - v[-2]) / dt[-1]
    return a


def _loaded_figures(
    name: str, series: JointSeries, inertia: float, samples: int, simulated: float = 0.0
) -> Requirement:
    """The requirement of one joint's series with ``inertia`` J: tau + (J - J_run) qdd, signed.

    Args:
      name: Joint name.
      series: The joint's logged series; its torque includes J_run qdd.
      inertia: The drive's reflected inertia J [kg m^2].
      samples: Samples in the window.
      simulated: The rotor inertia J_run the run simulated [kg m^2].
    """
    if simulated > 0.0 and series.step_accel is not None:
        # The run's torque holds its rotor's J_run qdd exactly, with the acceleration the run
        # applied (a forward difference): the drive's J - J_run is added with that one too,
        # so a drive with the simulated rotor gets the simulated torque itself.
        qdds = series.step_accel
    else:
        qdds = series.accel  # a rigid run: the central estimate of qdd
    rigid = series.torque - simulated * qdds
    total = series.torque + (inertia - simulated) * qdds
    mag = np.abs(total)
    k = int(np.argmax(mag))
    qdd = float(qdds[k])
    return Requirement(
        name=name,
        peak_torque_nm=float(mag[k]),
        rms_torque_nm=float(np.sqrt(np.mean(total**2))),
        peak_speed_radps=float(np.max(np.abs(series.speed))),
        peak_power_w=float(np.max(np.abs(total * series.speed))),
        operating_points=pareto_front(series.speed, total),
        samples=samples,
        reflected_inertia_kgm2=inertia,
        simulated_inertia_kgm2=simulated,
        peak_sample=PeakSample(
            joint=name,
            time_s=float(series.time[k]),
            rigid_nm=float(rigid[k]),
            inertia_nm=inertia * qdd,
            accel_radps2=qdd,
        ),
        series=series,
    )


def requirement_from_series(
    name: str,
    time: np.ndarray,
    velocity: np.ndarray,
    torque: np.ndarray,
    window: tuple[float, float] | None = None,
    simulated_inertia: float = 0.0,
) -> Requirement:
    """The requirement of one joint as simulated, from its time series, with the series attached.

    The acceleration is taken over the whole series (:func:`joint_acceleration`), then every
    figure is computed over ``window`` [s] (default: all samples). :func:`with_inertia` turns
    the result into the requirement of a drive with a given reflected inertia.

    Args:
      name: Joint name.
      time: Sample times [s], shape (N,), strictly increasing.
      velocity: Joint velocity [rad/s], shape (N,).
      torque: Joint torque [N m], shape (N,), as logged (with J_run qdd in it, if any).
      window: (t0, t1) [s]; samples within half a step of it count.
      simulated_inertia: The rotor inertia J_run the run simulated at this joint [kg m^2];
        0 for a rigid-body run.

    Raises:
      ConfigError: Fewer than 2 samples, non-increasing times, no sample in the window, or
        ``simulated_inertia`` not finite or negative.
    """
    t = np.asarray(time, dtype=float)
    v = np.asarray(velocity, dtype=float)
    tau = np.asarray(torque, dtype=float)
    if v.shape != t.shape or tau.shape != t.shape:
        raise ConfigError(
            f"{name}: time {t.shape}, velocity {v.shape} and torque {tau.shape} must have one "
            "shape (N,)"
        )
    accel = joint_acceleration(t, v)
    step = np.empty_like(v)
    step[:-1] = np.diff(v) / np.diff(t)
    step[-1] = step[-2] if v.size > 1 else 0.0  # the last sample has no next velocity
    keep = _window_mask(t, window, name)
    series = JointSeries(t[keep], v[keep], tau[keep], accel[keep], step[keep])
    if not (math.isfinite(simulated_inertia) and simulated_inertia >= 0.0):
        raise ConfigError(
            f"{name}: simulated_inertia = {simulated_inertia!r}; valid range [0, inf) kg m^2"
        )
    return _loaded_figures(name, series, simulated_inertia, int(keep.sum()), simulated_inertia)


def _window_mask(t: np.ndarray, window: tuple[float, float] | None, where: str) -> np.ndarray:
    if window is None:
        return np.ones(t.shape, dtype=bool)
    t0, t1 = window
    half_step = 0.5 * float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    keep = (t >= t0 - half_step) & (t <= t1 + half_step)
    if not keep.any():
        raise ConfigError(
            f"{where}: no samples in the steady window {t0}-{t1} s "
            f"(the log spans {t[0]:.3f}-{t[-1]:.3f} s)"
        )
    return keep


def with_inertia(req: Requirement, inertia: float) -> Requirement:
    """``req`` for a drive whose rotating parts reflect ``inertia`` J [kg m^2] to the joint.

    Sample by sample tau_total(t) = tau(t) + (J - J_run) qdd(t), with its sign (an acceleration
    against the load torque lowers the total), then peak, RMS, peak power and the operating
    points of tau_total. J_run is ``req.simulated_inertia_kgm2``, the rotor the run simulated
    (its J_run qdd is in the logged tau already): 0 for a rigid-body run, where the term is the
    whole J qdd. J < J_run is valid, it takes off the share of the simulated rotor the drive
    does not have. For a role, each leg is loaded with its own J_run and the worst leg taken per
    quantity. Without a time series (a sweep, or a run without its MCAP) the term cannot be
    computed and ``req`` is returned unchanged, as it is for J = 0 on a rigid-body run.

    Raises:
      ConfigError: ``inertia`` not finite or negative.
    """
    if inertia < 0.0 or not math.isfinite(inertia):
        raise ConfigError(
            f"reflected_inertia_kgm2 = {inertia!r}; valid range [0, inf) kg m^2 (finite)"
        )
    # A role's simulated inertia is its members' largest, so 0 means no member had a rotor.
    if not req.has_series or (inertia == 0.0 and req.simulated_inertia_kgm2 == 0.0):
        return req
    if req.members:
        return _combine(req.name, [with_inertia(m, inertia) for m in req.members])
    assert req.series is not None
    return replace(
        _loaded_figures(req.name, req.series, inertia, req.samples, req.simulated_inertia_kgm2),
        worst_case_from=req.worst_case_from,
    )


WINDOWS = ("whole", "steady")
"""What a run's requirements cover: every sample (start, ramps, stops: a mission's whole
life), or the steady window only."""


def requirements_from_run(run_dir: str | Path, window: str = "whole") -> RequirementSet:
    """Per-joint requirements of one run directory written by ``scripts/run_trot.py``.

    The figures are read from ``summary.json`` (``whole_run``, or ``joints`` for the steady
    window); the operating points and the time series that the reflected-inertia term needs
    (velocity, torque, and the acceleration differentiated from the whole log) come from the
    run's MCAP over the same window when the MCAP is there (else the envelope check and the
    inertia term are skipped and the report says so). Over the whole run the peak requirement
    is that of the worst phase and the RMS that of the whole duty cycle.
    The rotor the run simulated per joint, summary key ``rotor_inertia_kgm2`` (zeros when the
    key is absent, as in summaries written before it existed), becomes each requirement's
    ``simulated_inertia_kgm2``.

    Raises:
      ConfigError: No such directory, no or malformed summary.json (a ``rotor_inertia_kgm2``
        that is not the 12 joints' finite inertias in [0, 10] kg m^2 included), unreadable
        MCAP.
    """
    if window not in WINDOWS:
        raise ConfigError(f"window = {window!r}; valid: {', '.join(repr(w) for w in WINDOWS)}")
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(f"{run_dir}: no such run directory")
    summary_path = run_dir / "summary.json"
    summary = _read_json(summary_path)
    if not isinstance(summary, Mapping):
        raise ConfigError(f"{summary_path}: not a run summary (expected a JSON object)")
    key = "whole_run" if window == "whole" else "joints"
    if key not in summary:
        raise ConfigError(
            f"{summary_path}: no '{key}' figures (a summary written before they existed); "
            "size with --window steady, or run it again"
        )
    figs = _joint_figures(summary.get(key), str(summary_path))
    phases = tuple(
        (str(p["name"]), float(p["t_start_s"]), float(p["t_end_s"]))
        for p in summary.get("phases", [])
        if isinstance(p, Mapping) and {"name", "t_start_s", "t_end_s"} <= set(p)
    )
    rotor = simulated_inertia(summary, str(summary_path))
    from_series: dict[str, Requirement] = {}
    samples = 0
    mcap = _find_mcap(run_dir)
    source = f"{run_dir} (summary.json"
    if mcap is not None:
        time, speed, torque = _series(mcap)
        span = [float(time[0]), float(time[-1])] if len(time) else None
        bounds = summary.get("steady_window_s") if window == "steady" else span
        if (
            not isinstance(bounds, list | tuple)
            or len(bounds) != 2
            or not all(isinstance(x, int | float) and math.isfinite(x) for x in bounds)
        ):
            raise ConfigError(
                f"{summary_path}: steady_window_s must be [t0, t1] in seconds"
                + (
                    " (the run has no steady window: size it with --window whole)"
                    if bounds is None
                    else ""
                )
            )
        win = (float(bounds[0]), float(bounds[1]))
        _window_mask(time, win, str(mcap))  # names the file when the window misses the log
        for k, j in enumerate(JOINTS):
            from_series[j] = requirement_from_series(
                j, time, speed[:, k], torque[:, k], window=win, simulated_inertia=rotor[j]
            )
        samples = from_series[JOINTS[0]].samples
        source += f" + {mcap.name}, {samples} samples in {win[0]:.2f}-{win[1]:.2f} s"
    source += ")"
    reqs = []
    for j in JOINTS:
        # The summary's figures are the requirement as simulated (rigid-body, or with the run's
        # rotor); the series (which reproduces them to round-off) gives the operating points
        # and the inertia term.
        r = from_series.get(j)
        reqs.append(
            Requirement(
                name=j,
                operating_points=r.operating_points if r else (),
                samples=r.samples if r else 0,
                reflected_inertia_kgm2=rotor[j],
                simulated_inertia_kgm2=rotor[j],
                series=r.series if r else None,
                **figs[j],
            )
        )
    what = "whole run" if window == "whole" else "steady window"
    return RequirementSet(tuple(reqs), f"{source}, {what}", "run", phases=phases, window=window)


def simulated_inertia(summary: Mapping[str, Any], where: str) -> dict[str, float]:
    """The rotor inertia a run simulated per joint, from its summary [kg m^2].

    Args:
      summary: The parsed summary.json.
      where: The file, for the error messages.

    Returns:
      {joint: J_run} for the 12 joints; zeros when the summary has no ``rotor_inertia_kgm2``
      (a rigid-body run from before the key existed).

    Raises:
      ConfigError: The key is not a mapping of the 12 joints, or a value is not a finite
        number in [0, 10] kg m^2 (the range of ``servo.rotor_inertia``).
    """
    key = "rotor_inertia_kgm2"
    raw = summary.get(key)
    if raw is None:
        return dict.fromkeys(JOINTS, 0.0)
    if not isinstance(raw, Mapping):
        raise ConfigError(
            f"{where}: {key} must be a mapping of the 12 joints to kg m^2, got {type(raw).__name__}"
        )
    missing = [j for j in JOINTS if j not in raw]
    if missing:
        raise ConfigError(f"{where}: {key}.{missing[0]} missing; valid joints: {', '.join(JOINTS)}")
    out = {}
    for j in JOINTS:
        value = raw[j]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(
                f"{where}: {key}.{j} = {value!r}; must be a number, valid range "
                f"{describe_range(SIMULATED_INERTIA_SPEC)} kg m^2"
            )
        check_number(float(value), f"{where}: {key}.{j}", SIMULATED_INERTIA_SPEC)
        out[j] = float(value)
    return out


def _find_mcap(run_dir: Path) -> Path | None:
    found = sorted(p for p in run_dir.glob("*.mcap") if ".INCOMPLETE" not in p.name)
    if not found:
        return None
    preferred = run_dir / "trot.mcap"
    return preferred if preferred in found else found[0]


def _series(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time (N,), velocity (N, 12), effort (N, 12)) of a run's MCAP, the whole log."""
    from quadsim.mcap_log import read_mcap  # the MCAP reader is only needed for runs

    try:
        data = read_mcap(path)
    except QuadsimError as exc:
        raise ConfigError(str(exc)) from None
    time = data.get("time")
    vel, eff = data.get("velocity"), data.get("effort")
    if time is None or vel is None or eff is None or vel.ndim != 2 or vel.shape[1] != len(JOINTS):
        raise ConfigError(f"{path}: no /joint_states with {len(JOINTS)} joints")
    if len(time) < 2 or not np.all(np.diff(time) > 0.0):
        raise ConfigError(
            f"{path}: /joint_states needs >= 2 samples at strictly increasing times to "
            "differentiate the velocity"
        )
    return np.asarray(time, dtype=float), np.asarray(vel, float), np.asarray(eff, float)


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None


def requirements_from_sweep(path: str | Path) -> RequirementSet:
    """Per-joint worst case over the ok variants of a sweep results JSON.

    The file is a list of variants (or ``{"variants": [...]}``), each a mapping with
    ``"status"`` (``"ok"`` or ``"failed"``) and, when ok, ``"joints"`` in the summary.json
    format (``scripts/sweep.py`` writes such a ``results.json``). A variant is named by its
    ``name``, ``label`` or ``id`` key, else by its index, followed by its parameter ``values``.
    Failed variants are returned for the report; their loads are unknown, so the sizing holds
    only for the variants that ran. A sweep has no time series, so no inertia term is added
    to its figures (J_run is taken as 0); a row's ``rotor_inertia_kgm2`` says which rotor the
    variant simulated, whose J qdd its figures then already hold.

    Raises:
      ConfigError: Malformed file, a malformed ok variant, or no ok variant at all.
    """
    path = Path(path)
    doc = _read_json(path)
    variants = doc.get("variants") if isinstance(doc, Mapping) else doc
    if not isinstance(variants, list):
        raise ConfigError(f"{path}: a sweep result must be a list of variants")
    ok: list[tuple[str, dict[str, dict[str, float]]]] = []
    failed: list[FailedVariant] = []
    for i, v in enumerate(variants):
        if not isinstance(v, Mapping):
            raise ConfigError(f"{path}: variant [{i}] must be a mapping")
        name = _variant_name(v, i)
        status = v.get("status")
        if status == "failed":
            reason = v.get("error") or v.get("reason") or v.get("message") or "no reason recorded"
            failed.append(FailedVariant(name, str(reason)))
        elif status == "ok":
            ok.append((name, _joint_figures(v.get("joints"), f"{path}: {name}")))
        else:
            raise ConfigError(
                f"{path}: {name}.status = {status!r} is not valid; one of 'ok', 'failed'"
            )
    if not ok:
        raise ConfigError(
            f"{path}: no ok variant to size from ({len(failed)} failed, {len(variants)} in all)"
        )
    reqs = []
    for j in JOINTS:
        values: dict[str, float] = {}
        worst: list[tuple[str, str]] = []
        for attr in _SUMMARY_FIELDS.values():
            name, figs = max(ok, key=lambda item, a=attr: item[1][j][a])
            values[attr] = figs[j][attr]
            worst.append((attr, name))
        reqs.append(Requirement(name=j, worst_case_from=tuple(worst), **values))
    source = f"{path} (sweep: worst case over {len(ok)} ok variant(s), {len(failed)} failed)"
    return RequirementSet(tuple(reqs), source, "sweep", len(ok), tuple(failed))


def _variant_name(v: Mapping[str, Any], index: int) -> str:
    """A sweep variant's name for the report.

    ``name`` or ``label``, else ``#id`` (scripts/sweep.py rows), else ``variant[i]``; with the
    variant's parameter ``values`` appended so the report says which design it was.
    """
    for key in ("name", "label"):
        if v.get(key) not in (None, ""):
            name = str(v[key])
            break
    else:
        name = f"#{v['id']}" if v.get("id") not in (None, "") else f"variant[{index}]"
    values = v.get("values")
    if isinstance(values, Mapping) and values:
        shown = ", ".join(
            f"{k}={x:g}" if isinstance(x, int | float) else f"{k}={x}" for k, x in values.items()
        )
        name += f" ({shown})"
    return name


def load_requirements(path: str | Path, window: str = "whole") -> RequirementSet:
    """Requirements from a run directory, a run's summary.json, or a sweep results JSON.

    ``window`` ('whole' or 'steady') says what a run's requirements cover; a sweep's rows
    hold their steady figures.
    """
    path = Path(path)
    if path.is_dir():
        return requirements_from_run(path, window)
    if not path.exists():
        raise ConfigError(f"{path}: no such run directory or sweep results file")
    if path.name == "summary.json":
        return requirements_from_run(path.parent, window)
    return requirements_from_sweep(path)


def role_requirements(reqs: Sequence[Requirement]) -> dict[str, Requirement]:
    """One requirement per role: the worst of its four legs, operating points merged."""
    by_name = {r.name: r for r in reqs}
    out = {}
    for role in JOINT_ROLES:
        members = [by_name[f"{leg}_{role}"] for leg in LEGS if f"{leg}_{role}" in by_name]
        if members:
            out[role] = _combine(role, members)
    return out


def _combine(name: str, members: Sequence[Requirement]) -> Requirement:
    """The worst of ``members`` quantity by quantity, operating points merged.

    The inertias are not worst cases but labels: the role keeps the members' largest (they
    share one, the role's ``servo.rotor_inertia`` or the candidate's J_refl), and
    :func:`with_inertia` loads each member with its own J_run.
    """
    values: dict[str, float] = {}
    worst: list[tuple[str, str]] = []
    for attr in _SUMMARY_FIELDS.values():
        top = max(members, key=lambda r, a=attr: getattr(r, a))
        values[attr] = getattr(top, attr)
        variant = dict(top.worst_case_from).get(attr)  # set when the joint came from a sweep
        worst.append((attr, top.name if variant is None else f"{top.name} in {variant}"))
    pts = [p for r in members for p in r.operating_points]
    front = pareto_front(*np.array(pts).T) if pts else ()
    peak = max(members, key=lambda r: r.peak_torque_nm).peak_sample
    return Requirement(
        name=name,
        operating_points=front,
        samples=sum(r.samples for r in members),
        worst_case_from=tuple(worst),
        reflected_inertia_kgm2=max(r.reflected_inertia_kgm2 for r in members),
        simulated_inertia_kgm2=max(r.simulated_inertia_kgm2 for r in members),
        peak_sample=peak,
        members=tuple(members),
        **values,
    )


# --------------------------------------------------------------------------- selection


@dataclass(frozen=True)
class Margins:
    """available / required - 1 per criterion (>= 0 is covered), requirement x factors."""

    continuous: float
    """Continuous torque vs SF x RMS torque."""
    peak: float
    """Peak torque vs SF x peak torque."""
    speed: float
    """Maximum speed vs SF_speed x peak speed."""
    power: float
    """Envelope maximum power vs SF x SF_speed x peak power."""
    envelope: float | None
    """Smallest envelope torque / (SF |tau|) - 1 over the operating points at SF_speed |w|;
    None when no time series was available."""
    envelope_worst_point: tuple[float, float] | None = None
    """(|w|, |tau|) measured point that set ``envelope`` [rad/s, N m]."""

    def worst(self) -> float:
        """The smallest margin: >= 0 means every criterion is met."""
        vals = [self.continuous, self.peak, self.speed, self.power]
        if self.envelope is not None:
            vals.append(self.envelope)
        return min(vals)

    def failing(self) -> list[str]:
        """Names of the criteria below zero."""
        names = ["continuous", "peak", "speed", "power", "envelope"]
        return [n for n in names if (m := getattr(self, n)) is not None and m < -_TOL]


def _margin(available: float, required: float) -> float:
    if required <= 0.0:
        return math.inf
    return available / required - 1.0


def evaluate(drive: Drive, req: Requirement, sf: float, sf_speed: float) -> Margins:
    """Margins of ``drive`` against ``req`` with factor ``sf`` on torque, ``sf_speed`` on speed.

    ``req`` is the requirement as simulated; the drive's reflected inertia is put in first
    (:func:`with_inertia`), so every criterion sees tau + (J - J_run) qdd when a time series is
    there (tau + J qdd for a rigid-body run).
    """
    return _margins(drive, with_inertia(req, drive.reflected_inertia_kgm2), sf, sf_speed)


def _margins(drive: Drive, req: Requirement, sf: float, sf_speed: float) -> Margins:
    """Margins of ``drive`` against a requirement that already includes its inertia."""
    env: float | None = None
    worst_pt: tuple[float, float] | None = None
    if req.operating_points:
        pts = np.array(req.operating_points)
        loaded = pts[:, 1] > 0.0
        if loaded.any():
            w, tau = pts[loaded, 0], pts[loaded, 1]
            ratio = drive.available_torque(sf_speed * w) / (sf * tau)
            k = int(np.argmin(ratio))
            env = float(ratio[k] - 1.0)
            worst_pt = (float(w[k]), float(tau[k]))
        else:
            env = math.inf
    return Margins(
        continuous=_margin(drive.continuous_torque_nm, sf * req.rms_torque_nm),
        peak=_margin(drive.peak_torque_nm, sf * req.peak_torque_nm),
        speed=_margin(drive.max_speed_radps, sf_speed * req.peak_speed_radps),
        power=_margin(drive.max_power_w(), sf * sf_speed * req.peak_power_w),
        envelope=env,
        envelope_worst_point=worst_pt,
    )


@dataclass(frozen=True)
class Selection:
    """The drive chosen for one joint or role, or why there is none."""

    name: str
    """Joint or role."""
    group: str
    """``joint`` or ``role``."""
    joints: tuple[str, ...]
    """The joints this selection serves (one for a joint, four for a role)."""
    requirement: Requirement
    """What was measured: the requirement as simulated (rigid-body, or with the run's rotor)."""
    covered: bool
    """True when some drive meets every criterion."""
    drive: Drive | None
    """The lightest covering drive; when uncovered, the closest candidate (largest worst
    margin)."""
    margins: Margins | None
    """Margins of ``drive``."""
    shortfalls: tuple[str, ...] = ()
    """When uncovered: each criterion ``drive`` misses, with the numbers."""
    feasible: int = 0
    """How many candidates cover the requirement."""
    candidates: int = 0
    """How many candidates were checked."""
    passing: tuple[tuple[str, int], ...] = ()
    """(criterion, candidates meeting it) to show which criterion rules the catalogue out."""
    loaded: Requirement | None = None
    """The requirement ``drive`` was checked against: ``requirement`` with the drive's reflected
    inertia in place of the run's rotor (tau + (J - J_run) qdd); equal to ``requirement``
    without a time series."""
    inertia_unknown: tuple[str, ...] = ()
    """Labels of the candidates evaluated without (part of) their inertia, which the catalogue
    does not have: their margins are upper bounds."""

    @property
    def need(self) -> Requirement:
        """The requirement of the shown drive (``loaded``, else the rigid-body one)."""
        return self.loaded if self.loaded is not None else self.requirement


@dataclass(frozen=True)
class SizingResult:
    """Per-joint and per-role selections of one requirement set."""

    joints: tuple[Selection, ...]
    """One per joint, in :data:`quadsim.params.JOINTS` order."""
    roles: tuple[Selection, ...]
    """One per role (abduction, hip, knee), covering all four legs."""
    safety_factor: float
    """Factor on torque [-]."""
    speed_factor: float
    """Factor on speed [-]."""
    requirements: RequirementSet
    """The input."""
    catalogue_path: str
    """Catalogue used."""

    @property
    def uncovered(self) -> tuple[Selection, ...]:
        """Joints and roles nothing covers."""
        return tuple(s for s in self.joints + self.roles if not s.covered)


def _check_factors(sf: float, sf_speed: float) -> None:
    check_number(float(sf), "safety factor (torque)", FACTOR_SPEC)
    check_number(float(sf_speed), "speed factor", FACTOR_SPEC)


def select(
    req: Requirement,
    catalogue: Catalogue,
    sf: float = DEFAULT_SAFETY_FACTOR,
    sf_speed: float = DEFAULT_SPEED_FACTOR,
    *,
    group: str = "joint",
    joints: Iterable[str] | None = None,
) -> Selection:
    """The lightest drive of ``catalogue`` covering ``req`` (ties: larger worst margin).

    Raises:
      ConfigError: A factor outside [1, 10], or a catalogue with no candidate at all.
    """
    _check_factors(sf, sf_speed)
    drives = catalogue.drives()
    if not drives:
        raise ConfigError(f"{catalogue.path}: the catalogue yields no drive candidate")
    loads: dict[float, Requirement] = {}  # drives sharing an inertia share the computation
    scored = []
    for d in drives:
        j = d.reflected_inertia_kgm2
        if j not in loads:
            loads[j] = with_inertia(req, j)
        scored.append((d, loads[j], _margins(d, loads[j], sf, sf_speed)))
    feasible = [(d, r, m) for d, r, m in scored if m.worst() >= -_TOL]
    criteria = ("continuous", "peak", "speed", "power", "envelope")
    passing = tuple(
        (c, sum(1 for *_, m in scored if getattr(m, c) is None or getattr(m, c) >= -_TOL))
        for c in criteria
        if c != "envelope" or req.operating_points
    )
    common = dict(
        name=req.name,
        group=group,
        joints=tuple(joints) if joints is not None else (req.name,),
        requirement=req,
        feasible=len(feasible),
        candidates=len(scored),
        passing=passing,
        inertia_unknown=tuple(d.label for d in drives if not d.inertia_known),
    )
    if feasible:
        drive, loaded, margins = min(
            feasible, key=lambda drm: (drm[0].mass_kg, -drm[2].worst(), drm[0].id)
        )
        return Selection(covered=True, drive=drive, margins=margins, loaded=loaded, **common)
    drive, loaded, margins = max(scored, key=lambda drm: (drm[2].worst(), -drm[0].mass_kg))
    return Selection(
        covered=False,
        drive=drive,
        margins=margins,
        loaded=loaded,
        shortfalls=tuple(_shortfalls(drive, margins, loaded, sf, sf_speed)),
        **common,
    )


def rotor_mismatch(req: Requirement, inertia: float) -> tuple[tuple[str, float], ...]:
    """The joints of ``req`` whose simulated rotor is far from a drive's inertia.

    Args:
      req: A joint's or a role's requirement as simulated.
      inertia: The drive's reflected inertia J_refl [kg m^2].

    Returns:
      ((joint, J_run [kg m^2]), ...) where abs(J_refl - J_run) > :data:`ROTOR_MISMATCH` x
      max(J_refl, J_run): there the correction (J_refl - J_run) qdd is first-order only, since
      a different rotor changes the impacts the run simulated. Empty when they agree.
    """
    out = []
    for m in req.members or (req,):
        j_run = m.simulated_inertia_kgm2
        if abs(inertia - j_run) > ROTOR_MISMATCH * max(inertia, j_run):
            out.append((m.name, j_run))
    return tuple(out)


def _simulates_rotor(reqs: RequirementSet) -> bool:
    """True when the run simulated a rotor at some joint (its torques include J_run qdd)."""
    return any(r.simulated_inertia_kgm2 > 0.0 for r in reqs.requirements)


def _incl(req: Requirement) -> str:
    """`` incl. inertia`` note for a figure that contains the J qdd term."""
    j = req.reflected_inertia_kgm2
    return f" incl. reflected inertia {j:.3g} kg m^2" if j > 0.0 else ""


def _shortfalls(d: Drive, m: Margins, req: Requirement, sf: float, sfs: float) -> list[str]:
    out = []
    if m.continuous < -_TOL:
        need = sf * req.rms_torque_nm
        out.append(
            f"continuous torque {d.continuous_torque_nm:.1f} N m < {need:.1f} N m "
            f"({sf:g} x RMS {req.rms_torque_nm:.1f}{_incl(req)}), "
            f"short by {need - d.continuous_torque_nm:.1f}"
        )
    if m.peak < -_TOL:
        need = sf * req.peak_torque_nm
        out.append(
            f"peak torque {d.peak_torque_nm:.1f} N m < {need:.1f} N m "
            f"({sf:g} x {req.peak_torque_nm:.1f}{_incl(req)}), "
            f"short by {need - d.peak_torque_nm:.1f}"
        )
    if m.speed < -_TOL:
        need = sfs * req.peak_speed_radps
        out.append(
            f"speed {d.max_speed_radps:.2f} rad/s < {need:.2f} rad/s "
            f"({sfs:g} x {req.peak_speed_radps:.2f}), short by {need - d.max_speed_radps:.2f}"
        )
    if m.power < -_TOL:
        need = sf * sfs * req.peak_power_w
        out.append(
            f"envelope power {d.max_power_w():.0f} W < {need:.0f} W "
            f"({sf:g} x {sfs:g} x {req.peak_power_w:.0f}{_incl(req)})"
        )
    if m.envelope is not None and m.envelope < -_TOL and m.envelope_worst_point is not None:
        w, tau = m.envelope_worst_point
        avail = float(d.available_torque(sfs * w))
        out.append(
            f"envelope: at {sfs * w:.2f} rad/s it gives {avail:.1f} N m < {sf * tau:.1f} N m "
            f"({sf:g} x {tau:.1f} measured at {w:.2f} rad/s{_incl(req)})"
        )
    return out


def size_drives(
    reqs: RequirementSet,
    catalogue: Catalogue,
    sf: float = DEFAULT_SAFETY_FACTOR,
    sf_speed: float = DEFAULT_SPEED_FACTOR,
) -> SizingResult:
    """Select a drive per joint and per role (one part number for all four legs)."""
    _check_factors(sf, sf_speed)
    joints = tuple(select(r, catalogue, sf, sf_speed) for r in reqs.requirements)
    roles = tuple(
        select(
            r,
            catalogue,
            sf,
            sf_speed,
            group="role",
            joints=[f"{leg}_{role}" for leg in LEGS],
        )
        for role, r in role_requirements(reqs.requirements).items()
    )
    return SizingResult(joints, roles, sf, sf_speed, reqs, catalogue.path)


# ------------------------------------------------------------------------------ output


def _finite(x: Any) -> Any:
    """JSON-safe copy: infinities (no requirement) become None."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    return x


def _peak_dict(p: PeakSample | None) -> dict | None:
    if p is None:
        return None
    return {
        "joint": p.joint,
        "time_s": p.time_s,
        "rigid_nm": p.rigid_nm,
        "inertia_nm": p.inertia_nm,
        "accel_radps2": p.accel_radps2,
    }


def _selection_dict(
    s: Selection, sf: float, sfs: float, catalogue: Catalogue | None, rotor: bool
) -> dict:
    r = s.requirement
    n = s.need
    d = s.drive
    m = s.margins
    return {
        "name": s.name,
        "group": s.group,
        "joints": list(s.joints),
        "covered": s.covered,
        "measured": {
            "peak_torque_nm": r.peak_torque_nm,
            "rms_torque_nm": r.rms_torque_nm,
            "peak_speed_radps": r.peak_speed_radps,
            "peak_power_w": r.peak_power_w,
            "operating_points": len(r.operating_points),
            "samples": r.samples,
            "worst_case_from": dict(r.worst_case_from),
            "simulated_inertia_kgm2": r.simulated_inertia_kgm2,
        },
        "with_inertia": {
            "included": n.reflected_inertia_kgm2 > 0.0,
            "reflected_inertia_kgm2": n.reflected_inertia_kgm2,
            "peak_torque_nm": n.peak_torque_nm,
            "rms_torque_nm": n.rms_torque_nm,
            "peak_power_w": n.peak_power_w,
            "operating_points": len(n.operating_points),
            "peak_sample": _peak_dict(n.peak_sample),
            "worst_case_from": dict(n.worst_case_from),
        },
        "required": {
            "continuous_torque_nm": sf * n.rms_torque_nm,
            "peak_torque_nm": sf * n.peak_torque_nm,
            "speed_radps": sfs * n.peak_speed_radps,
            "power_w": sf * sfs * n.peak_power_w,
            "rigid_peak_torque_nm": sf * r.peak_torque_nm,
            "rigid_continuous_torque_nm": sf * r.rms_torque_nm,
        },
        "drive": None
        if d is None
        else {
            "id": d.id,
            "label": d.label,
            "motor": d.motor_id,
            "reducer": d.reducer_id,
            "ratio": d.ratio,
            "mass_kg": d.mass_kg,
            "continuous_torque_nm": d.continuous_torque_nm,
            "peak_torque_nm": d.peak_torque_nm,
            "max_speed_radps": d.max_speed_radps,
            "max_power_w": d.max_power_w(),
            "reflected_inertia_kgm2": d.reflected_inertia_kgm2,
            "inertia_known": d.inertia_known,
            "inertia_missing": list(d.inertia_missing),
            "source": catalogue.source_of(d) if catalogue is not None else "",
        },
        "drive_is": "lightest covering" if s.covered else "closest (does not cover)",
        "margins": None
        if m is None
        else {
            "continuous": m.continuous,
            "peak": m.peak,
            "speed": m.speed,
            "power": m.power,
            "envelope": m.envelope,
            "envelope_worst_point": m.envelope_worst_point,
        },
        "shortfalls": list(s.shortfalls),
        "feasible": s.feasible,
        "candidates": s.candidates,
        "passing": dict(s.passing),
        "inertia_unknown": list(s.inertia_unknown),
        "rotor_mismatch": []
        if d is None or not rotor
        else [
            {"joint": j, "simulated_inertia_kgm2": x}
            for j, x in rotor_mismatch(r, d.reflected_inertia_kgm2)
        ],
    }


def inertia_included(res: SizingResult) -> bool:
    """True when the requirements had time series, so the J qdd term could be added."""
    return all(r.has_series for r in res.requirements.requirements)


def _with_phase(entry: dict, reqs: RequirementSet) -> dict:
    """Name the phase of every peak sample of a selection's dict (in place)."""

    def visit(node: Any) -> None:
        if isinstance(node, dict):
            p = node.get("peak_sample")
            if isinstance(p, dict) and "time_s" in p:
                p["phase"] = reqs.phase_at(p["time_s"])
            for v in node.values():
                visit(v)

    visit(entry)
    return entry


def result_to_dict(res: SizingResult, catalogue: Catalogue | None = None) -> dict[str, Any]:
    """The whole result as plain JSON-able data (``drives.json``)."""
    sf, sfs = res.safety_factor, res.speed_factor
    reqs = res.requirements
    rotor = _simulates_rotor(reqs)
    return _finite(
        {
            "source": reqs.source,
            "kind": reqs.kind,
            "ok_variants": reqs.ok_variants,
            "failed_variants": [{"name": f.name, "reason": f.reason} for f in reqs.failed_variants],
            "catalogue": res.catalogue_path,
            "safety_factor": sf,
            "speed_factor": sfs,
            "criteria": [
                "continuous_torque >= safety_factor x rms_torque",
                "peak_torque >= safety_factor x peak_torque",
                "max_speed >= speed_factor x peak_speed",
                "envelope max power >= safety_factor x speed_factor x peak_power",
                "every (speed_factor |w|, safety_factor |tau|) under the envelope",
            ],
            "envelope_model": ENVELOPE_MODEL,
            "inertia_model": INERTIA_MODEL,
            "inertia_included": inertia_included(res),
            "simulated_inertia_kgm2": {r.name: r.simulated_inertia_kgm2 for r in reqs.requirements},
            "margin": "available / required - 1",
            "window": reqs.window,
            "phases": [{"name": n, "t_start_s": a, "t_end_s": b} for n, a, b in reqs.phases],
            "joints": [
                _with_phase(_selection_dict(s, sf, sfs, catalogue, rotor), reqs) for s in res.joints
            ],
            "roles": [
                _with_phase(_selection_dict(s, sf, sfs, catalogue, rotor), reqs) for s in res.roles
            ],
            "uncovered": [s.name for s in res.uncovered],
            "total_mass_kg": total_mass(res),
        }
    )


CSV_COLUMNS = (
    "group",
    "name",
    "covered",
    "peak_torque_nm",
    "rms_torque_nm",
    "peak_speed_radps",
    "peak_power_w",
    "reflected_inertia_kgm2",
    "simulated_inertia_kgm2",
    "inertia_known",
    "peak_torque_incl_inertia_nm",
    "rms_torque_incl_inertia_nm",
    "req_continuous_nm",
    "req_peak_nm",
    "req_speed_radps",
    "drive",
    "motor",
    "reducer",
    "ratio",
    "mass_kg",
    "continuous_nm",
    "peak_nm",
    "max_speed_radps",
    "margin_continuous",
    "margin_peak",
    "margin_speed",
    "margin_power",
    "margin_envelope",
    "shortfall",
)


def result_to_csv(res: SizingResult) -> str:
    """The table as CSV (``drives.csv``): one row per joint, then one per role.

    ``peak_torque_nm`` ... ``peak_power_w`` are the simulated figures (rigid-body, or with the
    rotor ``simulated_inertia_kgm2`` the run had); the ``*_incl_inertia_nm`` ones and the
    ``req_*`` columns are those of the row's drive, with its reflected inertia in place of the
    simulated rotor. An uncovered row names the closest candidate, with ``covered``
    False and the shortfall.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    sf, sfs = res.safety_factor, res.speed_factor
    for s in res.joints + res.roles:
        r, n, d, m = s.requirement, s.need, s.drive, s.margins
        row: list[Any] = [
            s.group,
            s.name,
            s.covered,
            r.peak_torque_nm,
            r.rms_torque_nm,
            r.peak_speed_radps,
            r.peak_power_w,
            n.reflected_inertia_kgm2,
            r.simulated_inertia_kgm2,
            "" if d is None else d.inertia_known,
            n.peak_torque_nm,
            n.rms_torque_nm,
            sf * n.rms_torque_nm,
            sf * n.peak_torque_nm,
            sfs * n.peak_speed_radps,
        ]
        if d is None or m is None:
            row += [""] * 13
        else:
            row += [
                d.label,
                d.motor_id,
                d.reducer_id or "",
                d.ratio,
                d.mass_kg,
                d.continuous_torque_nm,
                d.peak_torque_nm,
                d.max_speed_radps,
                m.continuous,
                m.peak,
                m.speed,
                m.power,
                "" if m.envelope is None else m.envelope,
            ]
        row.append("; ".join(s.shortfalls))
        w.writerow(["" if isinstance(v, float) and not math.isfinite(v) else v for v in row])
    return buf.getvalue()


def total_mass(res: SizingResult) -> float | None:
    """Mass of the per-role drives on all four legs [kg], None if a role is uncovered."""
    if any(not s.covered for s in res.roles) or not res.roles:
        return None
    return float(sum(len(s.joints) * s.drive.mass_kg for s in res.roles if s.drive))


def _rotor_text(reqs: Sequence[Requirement]) -> str:
    """The simulated rotors per role, ``abduction 0.2312, hip ...``; per leg where they differ."""
    by_name = {r.name: r.simulated_inertia_kgm2 for r in reqs}
    parts = []
    for role in JOINT_ROLES:
        legs = [(leg, by_name[f"{leg}_{role}"]) for leg in LEGS if f"{leg}_{role}" in by_name]
        if len({x for _, x in legs}) == 1:
            parts.append(f"{role} {legs[0][1]:.4f}")
        elif legs:
            parts.append(f"{role} " + "/".join(f"{leg} {x:.4f}" for leg, x in legs))
    return ", ".join(parts)


def _pct(x: float | None) -> str:
    if x is None:
        return "n/a"
    if not math.isfinite(x):
        return "inf"
    return f"{100.0 * x:+.0f}%"


def _show_path(path: str) -> str:
    """``path`` relative to the working directory when it lies below it (shorter reports)."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return path


_LABEL = 40  # drive label width in the printed table


def format_table(res: SizingResult) -> str:
    """The printed report: per-joint table, then the per-role selection to order."""
    sf, sfs = res.safety_factor, res.speed_factor
    reqs = res.requirements
    with_series = inertia_included(res)
    lines = [
        f"Drive sizing for {reqs.source}",
        f"catalogue {_show_path(res.catalogue_path)}; safety factor {sf:g} on torque, "
        f"{sfs:g} on speed",
        "need = factor x measured (continuous vs RMS torque); margin = available / need - 1;",
        f"env = torque-speed envelope ({ENVELOPE_MODEL}).",
    ]
    if with_series:
        lines += [
            f"torque incl. inertia: {INERTIA_MODEL};",
            "rigid = factor x peak of the simulated torque alone; need peak and cont are those "
            "of the row's drive, J_refl its reflected inertia.",
        ]
    else:
        lines.append(
            "no time series: the reflected-inertia term J N^2 qdd could NOT be included "
            "(rigid-body torques only, an optimistic requirement for high-ratio drives)"
        )
    rotor = _simulates_rotor(reqs)
    if rotor:
        lines += [
            f"the run simulated rotors, J_run [kg m2]: {_rotor_text(reqs.requirements)}: its "
            "torques (the rigid column too) include J_run qdd,",
            (
                "so each drive adds only (J_refl - J_run) qdd, with qdd the forward difference "
                "(the acceleration the run applied; first-order: '~' notes a row whose "
                f"J_refl is off J_run by more than {ROTOR_MISMATCH:.0%} of the larger); in the "
                "peak lines below rigid = tau - J_run qdd."
                if with_series
                else "and without the time series no drive's (J_refl - J_run) qdd can be put "
                "in: the figures hold J_run, whatever the drive."
            ),
        ]
    if reqs.failed_variants:
        lines.append(
            f"WARNING: {len(reqs.failed_variants)} sweep variant(s) failed and are not covered "
            "by this sizing:"
        )
        lines += [f"  {f.name}: {f.reason}" for f in reqs.failed_variants]
    if not any(r.operating_points for r in reqs.requirements):
        lines.append("no time series: the envelope check is skipped (power check only)")
    head = (
        f"{'rigid':>6} {'need peak':>9} {'cont':>6} {'speed':>6} | "
        f"{'drive':<{_LABEL}} {'ratio':>5} {'mass':>6} {'J_refl':>7} | {'cont':>6} "
        f"{'peak':>6} {'speed':>7} {'env':>6}"
    )
    units = (
        f"{'':<13} {'[N m]':>6} {'[N m]':>9} {'[N m]':>6} {'[r/s]':>6} | {'':<{_LABEL}} "
        f"{'[-]':>5} {'[kg]':>6} {'[kg m2]':>7} | "
        f"{'margin':>6} {'margin':>6} {'margin':>7} {'margin':>6}"
    )
    rule = "-" * (14 + len(head))

    def flag(d: Drive | None) -> str:
        return "  inertia unknown" if d is not None and not d.inertia_known else ""

    def inertia(d: Drive) -> str:
        if not d.inertia_known and d.reflected_inertia_kgm2 == 0.0:
            return "unknown"
        return f"{d.reflected_inertia_kgm2:.4f}"

    def mismatch(s: Selection) -> list[str]:
        if not rotor or s.drive is None:
            return []
        far = rotor_mismatch(s.requirement, s.drive.reflected_inertia_kgm2)
        if not far:
            return []
        runs = sorted({x for _, x in far})
        where = (
            f"J_run {runs[0]:.4f}"
            if len(runs) == 1
            else "J_run " + ", ".join(f"{x:.4f} at {j}" for j, x in far)
        )
        return [
            f"{'':<13}   ~ {where} simulated vs J_refl {s.drive.reflected_inertia_kgm2:.4f}: "
            "the correction (J_refl - J_run) qdd is first-order only, the rotor changes the "
            "impacts"
        ]

    def block(sels: Sequence[Selection], first: str) -> list[str]:
        out = [f"{first:<13} {head}", units, rule]
        for s in sels:
            r, n, d = s.requirement, s.need, s.drive
            need = (
                f"{s.name:<13} {sf * r.peak_torque_nm:>6.1f} {sf * n.peak_torque_nm:>9.1f} "
                f"{sf * n.rms_torque_nm:>6.1f} {sfs * n.peak_speed_radps:>6.2f} | "
            )
            if s.covered and d is not None and s.margins is not None:
                m = s.margins
                out.append(
                    need + f"{d.label[:_LABEL]:<{_LABEL}} {d.ratio:>5g} {d.mass_kg:>6.3f} "
                    f"{inertia(d):>7} | "
                    f"{_pct(m.continuous):>6} {_pct(m.peak):>6} {_pct(m.speed):>7} "
                    f"{_pct(m.envelope):>6}" + flag(d)
                )
            else:
                closest = d.label if d is not None else "none"
                j = f", J_refl {inertia(d)} kg m2" if d is not None else ""
                out.append(need + f"UNCOVERED (closest: {closest}{j})" + flag(d))
                out += [f"{'':<13}   - {x}" for x in s.shortfalls]
            out += mismatch(s)
        return out

    lines += ["", "Per joint:"] + block(res.joints, "joint")
    lines += ["", "Per role (one part number for all four legs, worst leg):"]
    lines += block(res.roles, "role")
    if with_series:
        lines += [
            "",
            "Where each role's peak comes from (the drive above; tau + J qdd at one sample):",
        ]
        for s in res.roles:
            p = s.need.peak_sample
            if p is None or s.drive is None:
                continue
            simulated = next(
                (m.simulated_inertia_kgm2 for m in s.requirement.members if m.name == p.joint),
                s.requirement.simulated_inertia_kgm2,
            )
            phase = res.requirements.phase_at(p.time_s) if res.requirements else ""
            lines.append(
                f"  {s.name:<10} {s.need.peak_torque_nm:6.1f} N m at {p.joint} t = {p.time_s:.4f} s"
                + (f" ({phase})" if phase else "")
                + f" = rigid {p.rigid_nm:+.1f} + inertia {p.inertia_nm:+.1f} "
                f"(qdd {p.accel_radps2:+.0f} rad/s^2, J_refl {s.drive.reflected_inertia_kgm2:.4f}"
                + (f"; J_run {simulated:.4f} simulated" if rotor else "")
                + ")"
            )
    unknown = sorted({u for s in res.joints + res.roles for u in s.inertia_unknown})
    if unknown:
        lines += [
            "",
            "inertia unknown (evaluated without the missing inertia, so their margins are upper "
            "bounds): " + "; ".join(unknown),
        ]
    lines.append("")
    for s in res.roles:
        if s.covered and s.drive is not None:
            lines.append(
                f"order {len(s.joints)} x {s.drive.label} for the {s.name} joints "
                f"({len(s.joints) * s.drive.mass_kg:.2f} kg; {s.feasible} of {s.candidates} "
                "candidates cover)" + flag(s.drive)
            )
        else:
            passing = ", ".join(f"{c} {n}/{s.candidates}" for c, n in s.passing)
            lines.append(
                f"UNCOVERED: {s.name} joints: no catalogue drive covers them "
                f"(candidates meeting each criterion: {passing})"
            )
    mass = total_mass(res)
    if mass is not None:
        lines.append(f"total drive mass: {mass:.2f} kg")
    else:
        lines.append("total drive mass: not defined while a role is uncovered")
    return "\n".join(lines)


def write_outputs(res: SizingResult, out_dir: str | Path, catalogue: Catalogue) -> dict[str, Path]:
    """Write ``drives.json`` and ``drives.csv`` into ``out_dir``; returns the paths by kind."""
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        paths = {"json": out_dir / "drives.json", "csv": out_dir / "drives.csv"}
        paths["json"].write_text(
            json.dumps(result_to_dict(res, catalogue), indent=2, allow_nan=False) + "\n"
        )
        paths["csv"].write_text(result_to_csv(res))
    except OSError as exc:
        raise QuadsimError(f"{out_dir}: cannot write ({exc.strerror})") from None
    return paths
