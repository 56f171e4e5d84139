"""What a joint asks of its drive: peak, RMS, speed, power and the torque-speed points.

A :class:`Requirement` holds the figures as simulated, with the joint's time series when there
is one; :func:`with_inertia` turns it into the requirement of one drive by adding that drive's
reflected inertia sample by sample (:data:`INERTIA_MODEL`), and :func:`role_requirements` takes
the worst of the four legs per role. Reading them from a run or a sweep is
:mod:`quadsim.drives.sources`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from quadsim.errors import ConfigError
from quadsim.params import JOINT_ROLES, LEGS

INERTIA_MODEL = (
    "tau_total(t) = tau(t) + J_refl qdd(t) sample by sample, J_refl = (J_rotor + "
    "J_reducer_input) x ratio^2, qdd = central difference of the logged joint velocity"
)
"""The inertia term of :func:`with_inertia` in words, for ``drives.json``."""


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


PARETO_BINS = 256
"""Speed bins of :func:`pareto_front`'s prefilter [-]."""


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
    if t.size > PARETO_BINS:
        # Drop the samples a strictly faster one dominates, found by speed bins: the bin index
        # is monotone in |w|, so a sample of a higher bin is strictly faster, and a sample
        # whose torque does not beat every higher bin's maximum is off the front. The sort
        # below then sees a few hundred samples instead of a whole run's (a sizing sorts
        # some 500 series: 3.4 s -> a few ms); the front and its order are the same.
        span = float(w.max() - w.min())
        # An infinite speed, or a span so small its scale overflows, takes the plain sort.
        scale = PARETO_BINS / span if 0.0 < span < np.inf else np.inf
        if scale < np.inf:
            b = np.minimum(((w - w.min()) * scale).astype(np.int64), PARETO_BINS - 1)
            top = np.full(PARETO_BINS, -1.0)
            np.maximum.at(top, b, t)
            higher = np.append(np.maximum.accumulate(top[::-1])[::-1][1:], -1.0)
            kept = np.flatnonzero(t > higher[b])
            w, t = w[kept], t[kept]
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
