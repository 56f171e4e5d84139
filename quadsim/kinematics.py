"""Leg kinematics: foot position, foot Jacobian, singularity measures, inverse kinematics.

Conventions (those of :mod:`quadsim.model` and of every imported robot): the *hip frame* of a
leg is the trunk frame translated to the point where the abduction axis meets the base; x
forward, y left, z up. ``q = (theta1, theta2, theta3)`` = (``<leg>_abduction``, ``<leg>_hip``,
``<leg>_knee``), the model's joint positions. All functions are vectorised: ``q`` of shape
(..., 3) gives (..., 3) or (..., 3, 3).

Two descriptions of a leg share every function:

- the *closed form* of the paper's chain (Fig. 3: side swing about +x, then two pitch joints
  about +y, the thigh offset along y, calf and foot along -z, all zero with the leg straight
  down), used whenever a leg is exactly that chain, as the Table-1 robot and the Unitree
  models are::

      x  = -l1 sin(t2) - l2 sin(t2 + t3)
      z' = -l1 cos(t2) - l2 cos(t2 + t3)
      p  = R_x(t1) (x, s d, z')          s = +1 left legs, -1 right legs, d = abduction offset

- a *general chain* (:class:`Chain`) for any abduction-hip-knee leg: joint origins anywhere,
  axes of either sign, links and feet offset in any direction, knees bending either way
  (ANYmal's hind knees point the other way from Unitree's). It is the product of exponentials
  of the three joints' screws at the zero pose, p = T1(T2(T3(f))) with T_i x = o_i + R(a_i,
  t_i)(x - o_i), and its inverse kinematics solves the hip-knee triangle in the plane normal to
  the pitch axes, then refines by Newton's method where the axes are not exactly
  perpendicular and parallel.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from quadsim.errors import ReachError
from quadsim.params import leg_sign

PAPER_TOUCHDOWN = np.array([0.0, -np.deg2rad(12.32), 0.0])
"""The paper's end-of-swing configuration: theta1 = 0, theta2 = 12.32 deg forward (negative in
our sign convention), theta3 = 0, where |J| = 0 [rad]."""


@dataclass(frozen=True)
class Chain:
    """A general abduction-hip-knee chain at its zero pose (joints at ``ref``), hip frame.

    Built by :func:`quadsim.robot.chain_of` from a compiled model; every vector is in the hip
    frame (the base frame translated to the abduction axis) with the joints at ``ref``.
    """

    axes: np.ndarray
    """Unit joint axes a_1, a_2, a_3, shape (3, 3) = (joint, xyz) [-]."""
    anchors: np.ndarray
    """A point o_i on each joint axis, shape (3, 3) [m]; anchors[0] is the origin."""
    foot: np.ndarray
    """Foot centre f, shape (3,) [m]."""
    frames: np.ndarray
    """Orientation of each link's body frame, shape (3, 3, 3) [-]: the frame its inertial
    (:class:`quadsim.dynamics.LinkInertials`) is given in."""
    origins: np.ndarray
    """Origin of each link's body frame, shape (3, 3) [m]."""
    ref: np.ndarray
    """Joint positions of the zero pose (MuJoCo's ``qpos0``, the joints' ``ref``) [rad]."""

    def __post_init__(self) -> None:
        a1 = self.axes[0] / np.linalg.norm(self.axes[0])
        a2 = self.axes[1] - (self.axes[1] @ a1) * a1
        e2 = a2 / np.linalg.norm(a2)
        e3 = np.cross(a1, e2)
        basis = np.stack([a1, e2, e3])
        object.__setattr__(self, "basis", basis)
        # The hip-knee plane: coordinates (along e1, along e3) of the two pitch anchors and the
        # foot; the foot's e2 coordinate is the leg plane's lateral offset.
        object.__setattr__(self, "plane", self.anchors[1:] @ basis[[0, 2]].T)
        object.__setattr__(self, "foot_plane", self.foot @ basis[[0, 2]].T)
        object.__setattr__(self, "lateral", float(self.foot @ e2))
        object.__setattr__(self, "knee_sign", 1.0 if self.axes[2] @ e2 >= 0 else -1.0)
        # Exactly perpendicular abduction and parallel pitch axes: the triangle is the exact
        # inverse; otherwise it seeds Newton's method.
        # CAD exports are perpendicular and parallel to ~1e-11 rad, a foot error of 1e-11 m:
        # left to the triangle rather than to Newton's iterations.
        exact = (
            abs(float(self.axes[1] @ a1)) < 1e-9
            and np.linalg.norm(np.cross(self.axes[1], self.axes[2])) < 1e-9
        )
        object.__setattr__(self, "exact", bool(exact))
        # Which way "down" points in plane coordinates: the foot hangs below the hip.
        object.__setattr__(self, "down", -1.0 if e3[2] >= 0 else 1.0)
        # Facing: the sign of e1 along the trunk's forward axis.
        object.__setattr__(self, "forward", 1.0 if a1[0] >= 0 else -1.0)

    basis: np.ndarray = field(init=False, repr=False)
    plane: np.ndarray = field(init=False, repr=False)
    foot_plane: np.ndarray = field(init=False, repr=False)
    lateral: float = field(init=False, repr=False)
    knee_sign: float = field(init=False, repr=False)
    exact: bool = field(init=False, repr=False)
    down: float = field(init=False, repr=False)
    forward: float = field(init=False, repr=False)

    @property
    def thigh(self) -> float:
        """Hip axis to knee axis in the pitch plane [m]."""
        return float(np.linalg.norm(self.plane[1] - self.plane[0]))

    @property
    def calf(self) -> float:
        """Knee axis to foot centre in the pitch plane [m]."""
        return float(np.linalg.norm(self.foot_plane - self.plane[1]))


@dataclass(frozen=True)
class LegGeometry:
    """Kinematic constants of one leg.

    Without a ``chain`` (or with ``closed_form``) the leg is the paper's chain and ``offset``,
    ``thigh`` and ``calf`` define it; with a general ``chain`` they are its pitch-plane
    lengths, kept for reach checks and gait planning.
    """

    name: str
    """Leg name (FL, FR, RL, RR)."""
    hip: np.ndarray
    """Abduction-axis origin in the trunk frame, shape (3,) [m]."""
    offset: float
    """Signed lateral offset from the abduction axis to the thigh plane (+ left) [m]."""
    thigh: float
    """Hip axis to knee axis [m]."""
    calf: float
    """Knee axis to foot centre [m]."""
    chain: Chain | None = None
    """The general chain, or None for the paper's closed form."""
    closed_form: bool = True
    """Use the closed form (the chain is exactly the paper's); False: the general chain."""
    knee: str = "backward"
    """The way the knee bends at the robot's stance: 'backward' (the knee behind the
    hip-foot line, Unitree, the Table-1 robot) or 'forward' (ANYmal's hind legs)."""

    def __post_init__(self) -> None:
        if not self.closed_form and self.chain is None:
            raise ValueError("a leg without a chain must use the closed form")
        if self.knee not in KNEES:
            raise ValueError(f"knee = {self.knee!r}; valid: {', '.join(map(repr, KNEES))}")

    @property
    def reach(self) -> float:
        """Largest hip-to-foot distance in the leg plane, knee straight [m]."""
        return self.thigh + self.calf

    @property
    def general(self) -> bool:
        """True when the general chain's formulas apply."""
        return not self.closed_form

    def as_general(self) -> LegGeometry:
        """The same leg computed by the general chain's formulas (for tests)."""
        if self.chain is None:
            raise ValueError(f"leg {self.name} has no chain")
        return replace(self, closed_form=False)

    @property
    def neutral(self) -> np.ndarray:
        """The foot's (x, y) at the zero pose, hip frame [m].

        Where a neutral stance puts the foot (the lateral offset included).
        """
        if self.closed_form:
            return np.array([0.0, self.offset])
        return self.chain.foot[:2].copy()

    @classmethod
    def from_model(cls, model: mujoco.MjModel, leg: str) -> LegGeometry:
        """Geometry of ``leg`` read from a compiled model (any quadruped quadsim can read)."""
        from quadsim.robot.chain import leg_geometry

        leg_sign(leg)
        return leg_geometry(model, leg)


KNEES = ("backward", "forward")
"""Knee bend directions."""


def _planar(geom: LegGeometry, q2: np.ndarray, q3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = -geom.thigh * np.sin(q2) - geom.calf * np.sin(q2 + q3)
    z = -geom.thigh * np.cos(q2) - geom.calf * np.cos(q2 + q3)
    return x, z


def foot_position(geom: LegGeometry, q: np.ndarray) -> np.ndarray:
    """Foot centre in the hip frame [m], shape (..., 3)."""
    q = np.asarray(q, dtype=float)
    if geom.general:
        return _chain_foot(geom.chain, q)
    q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2]
    x, z = _planar(geom, q2, q3)
    c1, s1 = np.cos(q1), np.sin(q1)
    y0 = geom.offset
    return np.stack([x, y0 * c1 - z * s1, y0 * s1 + z * c1], axis=-1)


def foot_jacobian(geom: LegGeometry, q: np.ndarray) -> np.ndarray:
    """d(foot position)/dq in the hip frame, shape (..., 3, 3) [m/rad]."""
    q = np.asarray(q, dtype=float)
    if geom.general:
        return _chain_foot_jacobian(geom.chain, q)
    q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2]
    l1, l2 = geom.thigh, geom.calf
    x, z = _planar(geom, q2, q3)
    dx2 = -l1 * np.cos(q2) - l2 * np.cos(q2 + q3)
    dx3 = -l2 * np.cos(q2 + q3)
    dz2 = l1 * np.sin(q2) + l2 * np.sin(q2 + q3)
    dz3 = l2 * np.sin(q2 + q3)
    c1, s1 = np.cos(q1), np.sin(q1)
    y0 = geom.offset
    jac = np.empty(q.shape[:-1] + (3, 3))
    jac[..., 0, 0] = 0.0
    jac[..., 0, 1] = dx2
    jac[..., 0, 2] = dx3
    jac[..., 1, 0] = -y0 * s1 - z * c1
    jac[..., 1, 1] = -dz2 * s1
    jac[..., 1, 2] = -dz3 * s1
    jac[..., 2, 0] = y0 * c1 - z * s1
    jac[..., 2, 1] = dz2 * c1
    jac[..., 2, 2] = dz3 * c1
    return jac


def jacobian_determinant(geom: LegGeometry, q: np.ndarray) -> np.ndarray:
    """|J| of the foot Jacobian [m^3]; zero with the knee straight (the paper's singularity).

    Analytically |J| = -l1 l2 sin(t3) z', so it vanishes when t3 = 0 (or the foot is on the
    abduction axis, z' = 0).
    """
    return np.linalg.det(foot_jacobian(geom, q))


def condition_number(geom: LegGeometry, q: np.ndarray) -> np.ndarray:
    """2-norm condition number of the foot Jacobian [-]; infinite at a singularity."""
    s = np.linalg.svd(foot_jacobian(geom, q), compute_uv=False)
    with np.errstate(divide="ignore"):
        return np.where(s[..., -1] > 0, s[..., 0] / s[..., -1], np.inf)


def is_singular(geom: LegGeometry, q: np.ndarray, tol: float = 1e-3) -> np.ndarray:
    """True where |J| / (l1 l2 (l1 + l2)) < tol: the Jacobian has (nearly) lost rank."""
    scale = geom.thigh * geom.calf * geom.reach
    return np.abs(jacobian_determinant(geom, q)) / scale < tol


def _check_triangle(
    leg: str, p: np.ndarray, r: np.ndarray, l1: float, l2: float, tol: float
) -> None:
    """Refuse foot targets that the thigh and calf cannot reach.

    ``r`` are the targets' distances from the hip axis, ``l1`` and ``l2`` the thigh and calf
    [m], ``tol`` the relative tolerance.

    Raises:
      ReachError: Names the worst target, by how much it misses and the reachable range.
    """
    over, under = r - (l1 + l2), abs(l1 - l2) - r
    if np.any(over > tol * (l1 + l2)) or np.any(under > tol * (l1 + l2)):
        excess = np.maximum(over, under)
        i = int(np.argmax(excess.ravel()))
        kind = "beyond full extension" if over.ravel()[i] > under.ravel()[i] else "too close"
        raise ReachError(
            f"leg {leg}: foot target {np.round(p.reshape(-1, 3)[i], 6).tolist()} m is out "
            f"of reach by {excess.ravel()[i] * 1000:.3f} mm ({kind}; the leg reaches "
            f"{abs(l1 - l2):.3f} to {l1 + l2:.3f} m from the hip axis)"
        )


def inverse_kinematics(
    geom: LegGeometry,
    p: np.ndarray,
    knee: str = "backward",
    tol: float = 1e-9,
) -> np.ndarray:
    """Joint angles that put the foot centre at ``p`` (hip frame) [rad], shape (..., 3).

    Args:
      geom: Leg geometry.
      p: Foot targets in the hip frame, shape (..., 3) [m]; the foot must be below the
        abduction axis.
      knee: ``"backward"`` (knee angle <= 0, the model's joint range) or ``"forward"``.
      tol: Targets out of reach by at most this relative amount are put on the boundary
        (knee straight) instead of rejected [-].

    Raises:
      ReachError: A target is out of the workspace; the message says which and by how much.
    """
    if knee not in ("backward", "forward"):
        raise ValueError(f"knee = {knee!r}; valid: 'backward', 'forward'")
    p = np.asarray(p, dtype=float)
    if geom.general:
        return _chain_inverse(geom, p, knee, tol)
    px, py, pz = p[..., 0], p[..., 1], p[..., 2]
    d = geom.offset
    lateral_sq = py**2 + pz**2 - d**2
    if np.any(lateral_sq <= 0):
        i = int(np.argmax(lateral_sq.ravel() <= 0))
        raise ReachError(
            f"leg {geom.name}: target {p.reshape(-1, 3)[i].tolist()} is within the abduction "
            f"offset |d| = {abs(d):.4f} m of the abduction axis; no solution"
        )
    zp = -np.sqrt(lateral_sq)  # the foot below the hip
    q1 = np.arctan2(pz, py) - np.arctan2(zp, d)
    q1 = (q1 + np.pi) % (2 * np.pi) - np.pi
    r = np.hypot(px, zp)
    l1, l2 = geom.thigh, geom.calf
    _check_triangle(geom.name, p, r, l1, l2, tol)
    c3 = np.clip((r**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
    q3 = np.arccos(c3) * (-1.0 if knee == "backward" else 1.0)
    # u = -x, w = -z': atan2(u, w) = t2 + atan2(l2 sin t3, l1 + l2 cos t3)
    q2 = np.arctan2(-px, -zp) - np.arctan2(l2 * np.sin(q3), l1 + l2 * np.cos(q3))
    return np.stack([q1, q2, q3], axis=-1)


# --- Link kinematics for the Lagrange model (paper eqs. 2-3) ---------------------------------
#
# The paper's chain: the three links are the housing (side swing, the paper's m1), the thigh
# (m2) and the calf with its foot (m3). Link i turns with joints 1..i: joint axes in the hip
# frame are z1 = e_x and z2 = z3 = R_x(t1) e_y; the joint origins are o1 = 0,
# o2 = R_x(t1) (0, d, 0) and o3 = o2 + R_x(t1) R_y(t2) (0, 0, -l1). A link's CoM offset
# ``com[i]`` is given in the link's own body frame (MuJoCo's ``body_ipos``), which coincides
# with the hip frame at q = 0. A general chain's come after the closed form's.
# Arrays are built from closed-form entries rather than with np.cross / matrix products: the
# dynamics calls these inside integration loops, where numpy's per-call overhead dominates.

_LINK_JOINTS = np.tril(np.ones((3, 3)))
"""_LINK_JOINTS[i, j] = 1 where joint j moves link i (a serial chain: j <= i), else 0."""


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product a x b over the last axis (length 3), broadcasting the others; float64."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    # Written into one array instead of np.stack: the same arithmetic, a third of the calls.
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _rot_xy(c1: np.ndarray, s1: np.ndarray, ca: np.ndarray, sa: np.ndarray) -> np.ndarray:
    """R_x(t1) R_y(a) from the cosines and sines (numpy arrays), shape (..., 3, 3); float64."""
    out = np.empty(np.broadcast_shapes(c1.shape, ca.shape) + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = ca, 0.0, sa
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = s1 * sa, c1, -s1 * ca
    out[..., 2, 0], out[..., 2, 1], out[..., 2, 2] = -c1 * sa, s1, c1 * ca
    return out


def _check_coms(coms: np.ndarray) -> np.ndarray:
    coms = np.asarray(coms, dtype=float)
    if coms.shape != (3, 3):
        raise ValueError(f"coms has shape {coms.shape}; expected (3, 3) = (link, xyz)")
    return coms


def link_rotations(geom: LegGeometry, q: np.ndarray) -> np.ndarray:
    """Orientation of each link's body frame in the hip frame, shape (..., 3, 3, 3).

    ``R[..., i, :, :]`` maps link-i body coordinates to hip coordinates: for the paper's chain
    R_x(t1) for the housing, R_x(t1) R_y(t2) for the thigh and R_x(t1) R_y(t2 + t3) for the
    calf; for a general chain R(a1, t1) ... R(ai, ti) B_i, B_i the body's zero-pose frame.

    Args:
      geom: Leg geometry.
      q: Joint angles (t1, t2, t3), shape (..., 3) [rad].
    """
    q = np.asarray(q, dtype=float)
    if geom.general:
        return np.einsum("...iab,ibc->...iac", _chain_turns(geom.chain, q), geom.chain.frames)
    c1, s1 = np.cos(q[..., 0]), np.sin(q[..., 0])
    a2, a23 = q[..., 1], q[..., 1] + q[..., 2]
    return np.stack(
        [
            _rot_xy(c1, s1, np.ones_like(c1), np.zeros_like(c1)),
            _rot_xy(c1, s1, np.cos(a2), np.sin(a2)),
            _rot_xy(c1, s1, np.cos(a23), np.sin(a23)),
        ],
        axis=-3,
    )


def joint_axes(geom: LegGeometry, q: np.ndarray) -> np.ndarray:
    """Unit joint axes z_j in the hip frame, shape (..., 3, 3) = (joint, xyz) [-]."""
    q = np.asarray(q, dtype=float)
    if geom.general:
        return _chain_axes(geom.chain, _chain_turns(geom.chain, q))
    c1, s1 = np.cos(q[..., 0]), np.sin(q[..., 0])
    one, zero = np.ones_like(c1), np.zeros_like(c1)
    ex = np.stack([one, zero, zero], axis=-1)
    ey = np.stack([zero, c1, s1], axis=-1)  # R_x(t1) e_y: the two pitch axes
    return np.stack([ex, ey, ey], axis=-2)


def joint_origins(geom: LegGeometry, q: np.ndarray) -> np.ndarray:
    """A point on each joint axis in the hip frame, shape (..., 3, 3) = (joint, xyz) [m]."""
    q = np.asarray(q, dtype=float)
    if geom.general:
        return _chain_origins(geom.chain, _chain_turns(geom.chain, q))
    c1, s1 = np.cos(q[..., 0]), np.sin(q[..., 0])
    c2, s2 = np.cos(q[..., 1]), np.sin(q[..., 1])
    zero = np.zeros_like(c1)
    d, l1 = geom.offset, geom.thigh
    o2 = np.stack([zero, d * c1, d * s1], axis=-1)  # R_x(t1) (0, d, 0)
    # o2 + R_x(t1) R_y(t2) (0, 0, -l1)
    o3 = np.stack([-l1 * s2, d * c1 + l1 * s1 * c2, d * s1 - l1 * c1 * c2], axis=-1)
    return np.stack([np.zeros_like(o2), o2, o3], axis=-2)


def link_com_positions(geom: LegGeometry, coms: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Centre of mass of each link in the hip frame (r_{0,i} of eq. 8), shape (..., 3, 3) [m].

    c_i = o_i + R_i com_i: the link's joint origin plus its CoM offset turned with the link.

    Args:
      geom: Leg geometry.
      coms: CoM of (housing, thigh, calf) in each link's body frame, shape (3, 3) [m].
      q: Joint angles, shape (..., 3) [rad].

    Returns:
      Array indexed (..., link, xyz).
    """
    coms = _check_coms(coms)
    q = np.asarray(q, dtype=float)
    if geom.general:
        ch = geom.chain
        turns = _chain_turns(ch, q)
        # c_i = o_i(q) + C_i (c_i0 - o_i0): the link turns about its joint's anchor.
        c0 = ch.origins + np.einsum("iab,ib->ia", ch.frames, coms) - ch.anchors
        return _chain_origins(ch, turns) + np.einsum("...iab,ib->...ia", turns, c0)
    turned = np.einsum("...iab,ib->...ia", link_rotations(geom, q), coms)
    return joint_origins(geom, q) + turned


def _lever_arms(geom: LegGeometry, coms: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, ...]:
    """Joint axes z (..., j, xyz) and r_ij = c_i - o_j (..., i, j, xyz)."""
    q = np.asarray(q, dtype=float)
    c = link_com_positions(geom, coms, q)
    o = joint_origins(geom, q)
    return joint_axes(geom, q), c[..., :, None, :] - o[..., None, :, :]


def link_com_jacobians(geom: LegGeometry, coms: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Translational Jacobians J_L^(i) = d c_i / dq of eq. 2, shape (..., 3, 3, 3) [m/rad].

    Column j of link i is z_j x (c_i - o_j) for j <= i and zero otherwise.

    Args:
      geom: Leg geometry.
      coms: CoM of (housing, thigh, calf) in each link's body frame, shape (3, 3) [m].
      q: Joint angles, shape (..., 3) [rad].

    Returns:
      Array indexed (..., link i, xyz, joint j).
    """
    z, r = _lever_arms(geom, coms, q)
    jac = _cross(z[..., None, :, :], r) * _LINK_JOINTS[..., None]  # (..., i, j, xyz)
    return np.swapaxes(jac, -1, -2)


def link_angular_jacobians(geom: LegGeometry, q: np.ndarray) -> np.ndarray:
    """Rotational Jacobians J_A^(i) of eq. 3 (omega_i = J_A^(i) qdot), shape (..., 3, 3, 3) [-].

    Column j of link i is the joint axis z_j (hip frame) for j <= i and zero otherwise; the
    angular velocity is expressed in the hip (trunk) frame.

    Args:
      geom: Leg geometry.
      q: Joint angles, shape (..., 3) [rad].

    Returns:
      Array indexed (..., link i, xyz, joint j).
    """
    z = joint_axes(geom, q)  # (..., j, xyz)
    jac = z[..., None, :, :] * _LINK_JOINTS[..., None]  # (..., i, j, xyz)
    return np.swapaxes(jac, -1, -2)


def link_jacobian_derivatives(
    geom: LegGeometry, coms: np.ndarray, q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact partial derivatives of the link Jacobians with respect to q.

    For a serial chain of revolute joints, with r_ij = c_i - o_j and j, k <= i::

        d(z_j x r_ij)/dq_k = z_k x (z_j x r_ij)     k <= j  (joint k turns z_j and r_ij)
                           = z_j x (z_k x r_ik)     k >  j  (joint k only moves c_i)
        d z_j / dq_k       = z_k x z_j               k <  j, else 0

    These feed the analytic dH/dq of :meth:`quadsim.dynamics.LegDynamics.mass_matrix_derivative`.

    Args:
      geom: Leg geometry.
      coms: CoM of (housing, thigh, calf) in each link's body frame, shape (3, 3) [m].
      q: Joint angles, shape (..., 3) [rad].

    Returns:
      (dJ_L [m/rad^2], dJ_A [1/rad]), each indexed (..., link i, xyz, joint j, joint k).
    """
    z, r = _lever_arms(geom, coms, q)
    zj = z[..., None, :, None, :]  # broadcast to (..., i, j, k, xyz)
    zk = z[..., None, None, :, :]
    k_le_j = np.tril(np.ones((3, 3)))[..., None]  # [j, k] = 1 where k <= j
    k_lt_j = np.tril(np.ones((3, 3)), -1)[..., None]
    moves = (_LINK_JOINTS[:, :, None] * _LINK_JOINTS[:, None, :])[..., None]  # j, k <= i
    turned = _cross(zk, _cross(zj, r[..., :, :, None, :]))  # k <= j
    carried = _cross(zj, _cross(zk, r[..., :, None, :, :]))  # k > j
    d_lin = (k_le_j * turned + (1.0 - k_le_j) * carried) * moves
    d_ang = _cross(zk, zj) * (k_lt_j * moves)
    return np.moveaxis(d_lin, -1, -3), np.moveaxis(d_ang, -1, -3)


# --- The general chain ------------------------------------------------------------------------


def axis_rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation by ``angle`` about the unit ``axis`` (Rodrigues), shape angle.shape + (3, 3)."""
    x, y, z = (float(v) for v in axis)
    c, s = np.cos(angle), np.sin(angle)
    v = 1.0 - c
    return np.stack(
        [
            np.stack([c + x * x * v, x * y * v - z * s, x * z * v + y * s], axis=-1),
            np.stack([y * x * v + z * s, c + y * y * v, y * z * v - x * s], axis=-1),
            np.stack([z * x * v - y * s, z * y * v + x * s, c + z * z * v], axis=-1),
        ],
        axis=-2,
    )


_TURNS: list = [None, None, None]
"""The last (chain, joint angles, turns) of :func:`_chain_turns`: eq. 9's terms ask for the
same angles four or five times in a row (axes, origins, rotations, CoMs), and recomputing the
rotations was a fifth of a general-chain robot's control cost."""


def _chain_turns(ch: Chain, q: np.ndarray) -> np.ndarray:
    """C_i = R(a1, t1) ... R(ai, ti), shape (..., 3, 3, 3) = (link, 3, 3)."""
    q = np.asarray(q, dtype=float)
    last_ch, last_q, last = _TURNS
    if (
        last_ch is ch
        and last_q is not None
        and last_q.shape == q.shape
        and np.array_equal(last_q, q)
    ):
        return last
    turns = _chain_turns_of(ch, q)
    _TURNS[:] = [ch, q.copy(), turns]
    return turns


def _chain_turns_of(ch: Chain, q: np.ndarray) -> np.ndarray:
    t = q - ch.ref
    r1 = axis_rotation(ch.axes[0], t[..., 0])
    c2 = r1 @ axis_rotation(ch.axes[1], t[..., 1])
    c3 = c2 @ axis_rotation(ch.axes[2], t[..., 2])
    return np.stack([r1, c2, c3], axis=-3)


def _chain_axes(ch: Chain, turns: np.ndarray) -> np.ndarray:
    """z_1 = a_1, z_2 = C_1 a_2, z_3 = C_2 a_3, shape (..., 3, 3) = (joint, xyz)."""
    z1 = np.broadcast_to(ch.axes[0], turns.shape[:-3] + (3,))
    z2 = turns[..., 0, :, :] @ ch.axes[1]
    z3 = turns[..., 1, :, :] @ ch.axes[2]
    return np.stack([z1, z2, z3], axis=-2)


def _chain_origins(ch: Chain, turns: np.ndarray) -> np.ndarray:
    """The anchors carried by the joints before them, o_j(q), shape (..., 3, 3)."""
    o1 = np.broadcast_to(ch.anchors[0], turns.shape[:-3] + (3,))
    o2 = o1 + turns[..., 0, :, :] @ (ch.anchors[1] - ch.anchors[0])
    o3 = o2 + turns[..., 1, :, :] @ (ch.anchors[2] - ch.anchors[1])
    return np.stack([o1, o2, o3], axis=-2)


def _chain_foot(ch: Chain, q: np.ndarray) -> np.ndarray:
    turns = _chain_turns(ch, q)
    o3 = _chain_origins(ch, turns)[..., 2, :]
    return o3 + turns[..., 2, :, :] @ (ch.foot - ch.anchors[2])


def _chain_foot_jacobian(ch: Chain, q: np.ndarray) -> np.ndarray:
    turns = _chain_turns(ch, q)
    o = _chain_origins(ch, turns)
    z = _chain_axes(ch, turns)
    p = o[..., 2, :] + turns[..., 2, :, :] @ (ch.foot - ch.anchors[2])
    return np.swapaxes(_cross(z, p[..., None, :] - o), -1, -2)


def _plane_angle(v: np.ndarray) -> np.ndarray:
    """Angle of (x, z) plane vectors, measured the way a pitch axis turns them [rad]."""
    return np.arctan2(v[..., 1], v[..., 0])


def _chain_inverse(geom: LegGeometry, p: np.ndarray, knee: str, tol: float) -> np.ndarray:
    """Inverse kinematics of a general chain: the pitch triangle, then Newton's method."""
    ch = geom.chain
    e1, e2, e3 = ch.basis
    pe = np.stack([p @ e1, p @ e2, p @ e3], axis=-1)
    d = ch.lateral
    lateral_sq = pe[..., 1] ** 2 + pe[..., 2] ** 2 - d**2
    if np.any(lateral_sq <= 0):
        i = int(np.argmax(lateral_sq.ravel() <= 0))
        raise ReachError(
            f"leg {geom.name}: target {p.reshape(-1, 3)[i].tolist()} is within the lateral "
            f"offset |d| = {abs(d):.4f} m of the abduction axis; no solution"
        )
    # The foot hangs below the hip: its coordinate along e3 before the abduction turns it.
    uz = ch.down * np.sqrt(lateral_sq)
    t1 = np.arctan2(pe[..., 2], pe[..., 1]) - np.arctan2(uz, d)
    # The pitch triangle: hip anchor h, knee anchor k, foot f in (e1, e3) coordinates. A pitch
    # rotation by t maps plane angle ang to ang - t.
    h, k0 = ch.plane[0], ch.plane[1]
    thigh, calf = k0 - h, ch.foot_plane - k0
    l1, l2 = np.linalg.norm(thigh), np.linalg.norm(calf)
    target = np.stack([pe[..., 0], uz], axis=-1) - h
    r = np.linalg.norm(target, axis=-1)
    _check_triangle(geom.name, p, r, l1, l2, tol)
    c = np.clip((r**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
    psi = float(_plane_angle(calf) - _plane_angle(thigh))
    best = None
    for branch in (1.0, -1.0):
        # |thigh + R(t3) calf| = r: cos(psi - t3) = c.
        t3 = psi - branch * np.arccos(c)
        cs, sn = np.cos(t3), np.sin(t3)
        turned = np.stack([calf[0] * cs + calf[1] * sn, calf[1] * cs - calf[0] * sn], axis=-1)
        knee_vec = thigh + turned
        t2 = _plane_angle(knee_vec) - _plane_angle(target)
        # Which side of the hip-foot line the knee is on, in trunk terms: behind = backward.
        c2, s2 = np.cos(t2), np.sin(t2)
        kx = thigh[0] * c2 + thigh[1] * s2
        kz = thigh[1] * c2 - thigh[0] * s2
        side = (target[..., 0] * kz - target[..., 1] * kx) * ch.forward * ch.down * -1.0
        bend = np.where(side < 0, "backward", "forward")
        q = np.stack([t1, t2, ch.knee_sign * t3], axis=-1) + ch.ref
        pick = bend == knee
        best = q if best is None else np.where(pick[..., None], q, best)
    q = best
    q[..., 0] = (q[..., 0] - ch.ref[0] + np.pi) % (2 * np.pi) - np.pi + ch.ref[0]
    if not ch.exact:
        scale = float(np.linalg.norm(ch.foot)) + 1e-3
        for _ in range(8):
            err = p - _chain_foot(ch, q)
            if np.max(np.abs(err), initial=0.0) < 1e-12 * scale:
                break
            q = q + np.linalg.solve(_chain_foot_jacobian(ch, q), err[..., None])[..., 0]
    return q


def clamp_reach(geom: LegGeometry, p: np.ndarray, margin: float) -> np.ndarray:
    """Hip-frame targets of a general chain pulled within ``margin`` of its reach.

    In the pitch plane the target moves towards the hip anchor along their line until it is
    within ``margin`` (l1 + l2) of it (and no closer than |l1 - l2|); the abduction angle that
    points the plane at it is kept. The closed form's counterpart is
    :func:`quadsim.control.swing.reachable`.
    """
    ch = geom.chain
    e1, e2, e3 = ch.basis
    p = np.array(p, dtype=float)
    pe1, pe2, pe3 = p @ e1, p @ e2, p @ e3
    d = ch.lateral
    lateral = np.sqrt(np.maximum(pe2**2 + pe3**2 - d**2, 1e-12))
    uz = ch.down * lateral
    t1 = np.arctan2(pe3, pe2) - np.arctan2(uz, d)
    h = ch.plane[0]
    dx, dz = pe1 - h[0], uz - h[1]
    r = np.hypot(dx, dz)
    l1, l2 = ch.thigh, ch.calf
    hi, lo = margin * (l1 + l2), abs(l1 - l2) * (2.0 - margin)
    k = np.where(
        r > hi, hi / np.maximum(r, 1e-12), np.where(r < lo, lo / np.maximum(r, 1e-12), 1.0)
    )
    if np.all(k == 1.0):
        return p
    ux, uz2 = h[0] + k * dx, h[1] + k * dz
    c1, s1 = np.cos(t1), np.sin(t1)
    q2, q3 = d * c1 - uz2 * s1, d * s1 + uz2 * c1
    out = ux[..., None] * e1 + q2[..., None] * e2 + q3[..., None] * e3
    return np.where((k != 1.0)[..., None], out, p)
