"""The controller's per-tick arithmetic, compiled with Numba.

At 500 Hz the controller has about 40 us per tick (issue #8: the closed loop within twice the
cost of MuJoCo's own stepping); in numpy its hundred small array operations took 210 us, each
paying ~1 us of call overhead on arrays of three or twelve numbers. These functions do the
same arithmetic in compiled loops on preallocated arrays (no allocation per tick) and are
called from :class:`~quadsim.control.model_controller.ModelController`, a tick in three
calls (``tick_front``, ``tick_middle``, ``tick_back``); a swing plan's path and inverse
kinematics stay in numpy, its eq. 9, rates and CoM path are compiled (``swing_terms``).
``cache=True`` keeps the machine code in ``__pycache__`` after the first run.
docs/control.md and docs/performance.md give the measured costs.

Array conventions: legs in ``LEGS`` order, vectors world frame, rows of ``table`` as
:data:`quadsim.control.model_controller._COLS` describes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

STANCE, SWING, SEEK = 0, 1, 2


@njit(cache=True)
def smoothstep5(u: float) -> tuple[float, float]:
    """10 u^3 - 15 u^4 + 6 u^5 and its derivative."""
    return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u), 30.0 * u * u * (1.0 - u) * (1.0 - u)


@njit(cache=True)
def _matvec(m: np.ndarray, v: np.ndarray, out: np.ndarray, transpose: bool = False) -> None:
    """Write m v (or m^T v) into out; numba's ``@`` would need SciPy's BLAS."""
    rows, cols = (m.shape[1], m.shape[0]) if transpose else (m.shape[0], m.shape[1])
    for r in range(rows):
        s = 0.0
        for c in range(cols):
            s += (m[c, r] if transpose else m[r, c]) * v[c]
        out[r] = s


@njit(cache=True)
def schedule(
    t: float,
    touch: np.ndarray,
    feet: np.ndarray,
    state: np.ndarray,
    t_lift: np.ndarray,
    t_lo: np.ndarray,
    t_contact: np.ndarray,
    t_seek: np.ndarray,
    p1: np.ndarray,
    flight: float,
    period: float,
    ramp: float,
    contact_force: float,
    tolerance: float,
    stance: np.ndarray,
    scale: np.ndarray,
    lifting: np.ndarray,
    stepping: bool,
) -> int:
    """Advance every leg's state (stance, swing, search); return how many lift off now.

    A stance leg lifts off at its planned time; a swinging leg that feels the ground after
    half its flight is in stance at once (early touchdown); at the end of its flight it is in
    stance if its foot is within ``tolerance`` of the foothold (the force ramp presses it
    down), otherwise it searches downward until it touches (late touchdown). The indices of
    the legs lifting off are written to ``lifting``. While ``stepping`` is False no leg lifts
    off: its planned lift-offs pass by (the gait clock runs on).
    """
    n = 0
    for i in range(4):
        s = state[i]
        if s == STANCE:
            if t >= t_lift[i] and not stepping:
                while t_lift[i] <= t:
                    t_lift[i] += period
            elif t >= t_lift[i]:
                state[i] = SWING
                t_lo[i] = t
                t_lift[i] += period
                lifting[n] = i
                n += 1
        else:
            u = (t - t_lo[i]) / flight
            if touch[i] > contact_force and u > 0.5:
                state[i] = STANCE
                t_contact[i] = t
            elif s == SWING and u >= 1.0:
                if feet[i, 2] - p1[i, 2] < tolerance:
                    state[i] = STANCE
                    t_contact[i] = t
                else:
                    state[i] = SEEK
                    t_seek[i] = t
        on = state[i] == STANCE
        stance[i] = on
        if on and ramp > 0.0:
            r = min(1.0, (t - t_contact[i]) / ramp, (t_lift[i] - t) / ramp)
            scale[i] = max(0.0, r)
        else:
            scale[i] = 1.0
    return n


@njit(cache=True)
def footholds(
    pos: np.ndarray,
    yaw: float,
    v_avg: np.ndarray,
    v_cmd: float,
    t: float,
    t_lo: np.ndarray,
    flight: float,
    stance_half: float,
    neutral: np.ndarray,
    k: float,
    limit: float,
    ground_z: float,
    out: np.ndarray,
) -> None:
    """Footholds of flights ending at ``t_lo + flight`` (see ``ModelController._footholds``)."""
    c, s = math.cos(yaw), math.sin(yaw)
    vc = (v_cmd * c, v_cmd * s)
    for i in range(4):
        lead = max(t_lo[i] + flight - t, 0.0) + stance_half
        nx = c * neutral[i, 0] - s * neutral[i, 1]
        ny = s * neutral[i, 0] + c * neutral[i, 1]
        for a, n_a in ((0, nx), (1, ny)):
            fb = min(max(k * (v_avg[a] - vc[a]), -limit), limit)
            out[i, a] = pos[a] + n_a + vc[a] * lead + fb
        out[i, 2] = ground_z


@njit(cache=True)
def swing_reference(
    t: float,
    table: np.ndarray,
    t_lo: np.ndarray,
    flight: float,
    state: np.ndarray,
    t_seek: np.ndarray,
    p1: np.ndarray,
    touchdown_speed: float,
    out: np.ndarray,
) -> None:
    """Each leg's table row interpolated at ``t``; a searching leg keeps descending."""
    n = table.shape[1] - 1
    for i in range(4):
        u = min(max((t - t_lo[i]) / flight, 0.0), 1.0)
        x = u * n
        i0 = min(int(x), n - 1)
        a = x - i0
        for c in range(table.shape[2]):
            out[i, c] = table[i, i0, c] + a * (table[i, i0 + 1, c] - table[i, i0, c])
        if state[i] == SEEK:
            out[i, 0], out[i, 1] = p1[i, 0], p1[i, 1]
            out[i, 2] = p1[i, 2] - touchdown_speed * (t - t_seek[i])
            out[i, 3], out[i, 4], out[i, 5] = 0.0, 0.0, -touchdown_speed


@njit(cache=True)
def wrench(
    pos: np.ndarray,
    vel: np.ndarray,
    rot: np.ndarray,
    r_des: np.ndarray,
    omega_body: np.ndarray,
    com: np.ndarray,
    p_ref: np.ndarray,
    v_cmd: float,
    a_cmd: float,
    vz_ref: float,
    az_ref: float,
    dt: float,
    pos_limit: float,
    sway: np.ndarray,
    kp_p: np.ndarray,
    kd_p: np.ndarray,
    kp_r: np.ndarray,
    kd_r: np.ndarray,
    mass: float,
    gravity: float,
    inertia: np.ndarray,
    ref: np.ndarray,
    stance: np.ndarray,
    hips: np.ndarray,
    leg_mass: float,
    out: np.ndarray,
) -> None:
    """The desired wrench on the robot about its CoM, world frame (6,) [N, N m].

    m (a_cmd + Kp e_p + Kd e_v + g) from the trunk's position and velocity errors (the
    reference ``p_ref`` advances at the command, kept within ``pos_limit`` of the trunk),
    I (Kp e_R - Kd omega) from its attitude (``r_des``: heading along x, level or pitched
    with the ground), and the swinging legs'
    own acceleration relative to the trunk with its moment about the CoM. ``sway`` (3, 3) is
    the body sway's offset, velocity and acceleration; ``p_ref[2]``, ``vz_ref`` and
    ``az_ref`` the height reference and its derivatives.
    """
    p_ref[0] = min(max(p_ref[0] + v_cmd * dt, pos[0] - pos_limit), pos[0] + pos_limit)
    p_ref[1] = min(max(p_ref[1], pos[1] - pos_limit), pos[1] + pos_limit)
    v_ref = (v_cmd, 0.0, vz_ref)
    for a in range(3):
        acc = kp_p[a] * (p_ref[a] + sway[0, a] - pos[a]) + kd_p[a] * (
            v_ref[a] + sway[1, a] - vel[a]
        )
        acc += sway[2, a] + (a_cmd if a == 0 else (az_ref if a == 2 else 0.0))
        out[a] = mass * (acc + (gravity if a == 2 else 0.0))
    # Attitude error vee(M - M^T) / 2 with M = R_des R^T (the rotation still to go), world
    # frame; R_des = I gives vee(R^T - R) / 2.
    m = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            m[r, c] = r_des[r, 0] * rot[c, 0] + r_des[r, 1] * rot[c, 1] + r_des[r, 2] * rot[c, 2]
    err = (m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1])
    omega = np.empty(3)
    _matvec(rot, omega_body, omega)
    alpha = np.empty(3)
    for a in range(3):
        alpha[a] = 0.5 * kp_r[a] * err[a] - kd_r[a] * omega[a]
    # R I R^T alpha: the body-frame inertia turned into the world frame.
    body, turned = np.empty(3), np.empty(3)
    _matvec(rot, alpha, body, True)
    _matvec(inertia, body, turned)
    moment = np.empty(3)
    _matvec(rot, turned, moment)
    out[3], out[4], out[5] = moment[0], moment[1], moment[2]
    for i in range(4):
        if stance[i]:
            continue
        local = np.empty(3)
        for a in range(3):
            local[a] = ref[i, 15 + a] + hips[i, a]
        arm = np.empty(3)
        _matvec(rot, local, arm)
        f0, f1, f2 = leg_mass * ref[i, 18], leg_mass * ref[i, 19], leg_mass * ref[i, 20]
        r0, r1, r2 = arm[0] + pos[0] - com[0], arm[1] + pos[1] - com[1], arm[2] + pos[2] - com[2]
        out[0] += f0
        out[1] += f1
        out[2] += f2
        out[3] += r1 * f2 - r2 * f1
        out[4] += r2 * f0 - r0 * f2
        out[5] += r0 * f1 - r1 * f0


@njit(cache=True)
def qp_matrices(
    feet: np.ndarray,
    com: np.ndarray,
    wrench: np.ndarray,
    weight: np.ndarray,
    regularisation: float,
    smoothing: float,
    f_prev: np.ndarray,
    stance: np.ndarray,
    scale: np.ndarray,
    force_min: float,
    force_max: float,
    a: np.ndarray,
    h: np.ndarray,
    g: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
    sense: np.ndarray,
) -> None:
    """Hessian, gradient and bounds of the stance-force QP (``balance.ForceQP``)."""
    for i in range(4):
        rx, ry, rz = feet[i, 0] - com[0], feet[i, 1] - com[1], feet[i, 2] - com[2]
        c = 3 * i
        # Moment rows: [r]x.
        a[3, c + 1], a[3, c + 2] = -rz, ry
        a[4, c + 0], a[4, c + 2] = rz, -rx
        a[5, c + 0], a[5, c + 1] = -ry, rx
    for j in range(12):
        for k in range(12):
            s = 0.0
            for r in range(6):
                s += a[r, j] * weight[r] * a[r, k]
            h[j, k] = s
        h[j, j] += regularisation + smoothing
        s = 0.0
        for r in range(6):
            s += a[r, j] * weight[r] * wrench[r]
        g[j] = -(s + smoothing * f_prev[j])
    for i in range(4):
        for c in range(3):
            k = 3 * i + c
            if stance[i]:
                upper[k], lower[k], sense[k] = 1e30, -1e30, 0
            else:
                upper[k], lower[k], sense[k] = 0.0, 0.0, 5
        row = 12 + 5 * i + 4
        if stance[i]:
            upper[row], lower[row] = force_max * scale[i], force_min * scale[i]
        else:
            upper[row], lower[row] = 1e30, -1e30


@njit(cache=True)
def torques(
    jac: np.ndarray,
    qvel: np.ndarray,
    feet: np.ndarray,
    ref: np.ndarray,
    shift: np.ndarray,
    t: float,
    t_lo: np.ndarray,
    flight: float,
    kp_s: np.ndarray,
    kd_s: np.ndarray,
    stance: np.ndarray,
    f: np.ndarray,
    dof: np.ndarray,
    limit: np.ndarray,
    tau: np.ndarray,
    foot_ref: np.ndarray,
) -> None:
    """Joint torques: -J^T f in stance; J^T (Kp e + Kd de) + eq. 9 in swing; clamped.

    The swing path's end follows the current foothold (``shift`` from the planned one,
    blended in with the path's own smoothstep); ``foot_ref`` receives the targets.
    """
    vf = np.empty(12)
    _matvec(jac, qvel, vf)
    force = np.empty(12)
    for i in range(4):
        u = min(max((t - t_lo[i]) / flight, 0.0), 1.0)
        w, dw = smoothstep5(u)
        for a in range(3):
            k = 3 * i + a
            p = ref[i, a] + w * shift[i, a]
            v = ref[i, 3 + a] + dw / flight * shift[i, a]
            foot_ref[i, a] = p
            if stance[i]:
                force[k] = -f[k]
            else:
                force[k] = kp_s[k] * (p - feet[i, a]) + kd_s[k] * (v - vf[k])
    for j in range(12):
        d = dof[j]
        s = 0.0
        for k in range(12):
            s += jac[k, d] * force[k]
        leg = j // 3
        if not stance[leg]:
            s += ref[leg, 12 + j % 3]
        tau[j] = min(max(s, -limit[j]), limit[j])


@njit(cache=True)
def compensate(
    tau: np.ndarray,
    qvel: np.ndarray,
    dof: np.ndarray,
    damping: np.ndarray,
    friction: np.ndarray,
    speed: float,
    limit: np.ndarray,
) -> None:
    """Add the joints' viscous damping and dry friction to ``tau`` and clamp, in place.

    tau_j += b_j qdot_j + f_j tanh(qdot_j / speed), then |tau_j| <= limit_j.
    """
    for j in range(tau.shape[0]):
        v = qvel[dof[j]]
        s = tau[j] + damping[j] * v + friction[j] * math.tanh(v / speed)
        tau[j] = min(max(s, -limit[j]), limit[j])


# --- The tick, fused: three calls instead of a dozen ---------------------------------------
# Each call from Python costs ~0.2 us plus ~0.08 us per array argument, and every numpy
# operation between them ~1 us: the controller's tick spends more in that glue than in its
# arithmetic (docs/performance.md). These run the same kernels in the same order.


@njit(cache=True)
def tick_front(
    t: float,
    sensordata: np.ndarray,
    touch_adr: np.ndarray,
    site_xpos: np.ndarray,
    sites: np.ndarray,
    qvel: np.ndarray,
    v_avg: np.ndarray,
    v_alpha: float,
    feet: np.ndarray,
    touch: np.ndarray,
    state: np.ndarray,
    t_lift: np.ndarray,
    t_lo: np.ndarray,
    t_contact: np.ndarray,
    t_seek: np.ndarray,
    p1: np.ndarray,
    flight: float,
    period: float,
    ramp: float,
    contact_force: float,
    tolerance: float,
    stance: np.ndarray,
    scale: np.ndarray,
    lifting: np.ndarray,
    stepping: bool,
    start_time: float,
    offsets: np.ndarray,
    phase: np.ndarray,
) -> int:
    """Read the feet, average the trunk velocity, advance the schedule and the phases.

    Returns how many legs lift off now (:func:`schedule`); the phases are those of the gait
    clock from ``start_time`` on.
    """
    for i in range(4):
        touch[i] = sensordata[touch_adr[i]]
        for a in range(3):
            feet[i, a] = site_xpos[sites[i], a]
    for a in range(3):
        v_avg[a] += v_alpha * (qvel[a] - v_avg[a])
    n = schedule(
        t, touch, feet, state, t_lift, t_lo, t_contact, t_seek, p1, flight, period, ramp,
        contact_force, tolerance, stance, scale, lifting, stepping,
    )  # fmt: skip
    if t >= start_time:
        for i in range(4):
            x = (t - start_time) / period + offsets[i]
            phase[i] = x - math.floor(x)
    return n


@njit(cache=True)
def tick_middle(
    t: float,
    table: np.ndarray,
    t_lo: np.ndarray,
    flight: float,
    state: np.ndarray,
    t_seek: np.ndarray,
    p1: np.ndarray,
    touchdown_speed: float,
    ref: np.ndarray,
    qpos: np.ndarray,
    qvel: np.ndarray,
    xmat: np.ndarray,
    subtree_com: np.ndarray,
    trunk: int,
    r_des: np.ndarray,
    p_ref: np.ndarray,
    cmd: np.ndarray,
    dt: float,
    pos_limit: float,
    sway: np.ndarray,
    gains: np.ndarray,
    mass: float,
    gravity: float,
    inertia: np.ndarray,
    stance: np.ndarray,
    hips: np.ndarray,
    leg_mass: float,
    wrench_out: np.ndarray,
    feet: np.ndarray,
    weight: np.ndarray,
    regularisation: float,
    smoothing: float,
    f_prev: np.ndarray,
    scale: np.ndarray,
    force_min: float,
    force_max: float,
    a: np.ndarray,
    h: np.ndarray,
    g: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
    sense: np.ndarray,
) -> None:
    """The swing references, the trunk wrench and the stance-force QP's matrices.

    ``cmd`` holds (v_cmd, a_cmd, vz_ref, az_ref); ``gains`` the rows (kp_p, kd_p, kp_r,
    kd_r).
    """
    swing_reference(t, table, t_lo, flight, state, t_seek, p1, touchdown_speed, ref)
    rot = xmat[trunk].reshape(3, 3)
    com = subtree_com[trunk]
    wrench(
        qpos[0:3], qvel[0:3], rot, r_des, qvel[3:6], com, p_ref, cmd[0], cmd[1], cmd[2],
        cmd[3], dt, pos_limit, sway, gains[0], gains[1], gains[2], gains[3], mass, gravity,
        inertia, ref, stance, hips, leg_mass, wrench_out,
    )  # fmt: skip
    qp_matrices(
        feet, com, wrench_out, weight, regularisation, smoothing, f_prev, stance, scale,
        force_min, force_max, a, h, g, upper, lower, sense,
    )  # fmt: skip


@njit(cache=True)
def site_jacobians(
    cdof: np.ndarray,
    subtree_com: np.ndarray,
    site_xpos: np.ndarray,
    sites: np.ndarray,
    roots: np.ndarray,
    chains: np.ndarray,
    chain_len: np.ndarray,
    jac: np.ndarray,
) -> None:
    """The feet's translational Jacobians into ``jac`` (12, nv), as MuJoCo's ``mj_jacSite``.

    The same operations in the same order as ``mj_jac`` (engine_core_util.c): for each dof of
    the site's ancestor chain, ``cdof_lin + cdof_ang x (p - subtree_com[root])``; every other
    column 0. ``chains[i, :chain_len[i]]``: the dofs of foot i's chain.
    """
    for i in range(4):
        s, r = sites[i], roots[i]
        o0 = site_xpos[s, 0] - subtree_com[r, 0]
        o1 = site_xpos[s, 1] - subtree_com[r, 1]
        o2 = site_xpos[s, 2] - subtree_com[r, 2]
        for a in range(3):
            for c in range(jac.shape[1]):
                jac[3 * i + a, c] = 0.0
        for n in range(chain_len[i]):
            d = chains[i, n]
            c0, c1, c2 = cdof[d, 0], cdof[d, 1], cdof[d, 2]
            jac[3 * i, d] = cdof[d, 3] + (c1 * o2 - c2 * o1)
            jac[3 * i + 1, d] = cdof[d, 4] + (c2 * o0 - c0 * o2)
            jac[3 * i + 2, d] = cdof[d, 5] + (c0 * o1 - c1 * o0)


@njit(cache=True)
def tick_back(
    t: float,
    with_footholds: bool,
    qpos: np.ndarray,
    xmat: np.ndarray,
    trunk: int,
    v_avg: np.ndarray,
    v_cmd: float,
    t_lo: np.ndarray,
    flight: float,
    stance_half: float,
    neutral: np.ndarray,
    k: float,
    limit_xy: float,
    ground_z: float,
    footholds_out: np.ndarray,
    p1: np.ndarray,
    level: bool,
    shift: np.ndarray,
    jac: np.ndarray,
    qvel: np.ndarray,
    feet: np.ndarray,
    ref: np.ndarray,
    kp_s: np.ndarray,
    kd_s: np.ndarray,
    stance: np.ndarray,
    f: np.ndarray,
    dof: np.ndarray,
    limit: np.ndarray,
    tau: np.ndarray,
    foot_ref: np.ndarray,
    with_compensation: bool,
    damping: np.ndarray,
    friction: np.ndarray,
    friction_speed: float,
    cdof: np.ndarray,
    subtree_com: np.ndarray,
    site_xpos: np.ndarray,
    sites: np.ndarray,
    roots: np.ndarray,
    chains: np.ndarray,
    chain_len: np.ndarray,
) -> None:
    """The feet's Jacobians, footholds, the swing shift to them, torques, friction fed forward.

    The footholds are computed here unless the caller put them on a terrain
    (``with_footholds`` False); ``level``: the shift keeps the planned heights.
    """
    site_jacobians(cdof, subtree_com, site_xpos, sites, roots, chains, chain_len, jac)
    if with_footholds:
        yaw = math.atan2(xmat[trunk, 3], xmat[trunk, 0])
        footholds(
            qpos[0:3], yaw, v_avg, v_cmd, t, t_lo, flight, stance_half, neutral, k, limit_xy,
            ground_z, footholds_out,
        )  # fmt: skip
    for i in range(4):
        for a in range(3):
            shift[i, a] = footholds_out[i, a] - p1[i, a]
        if level:
            shift[i, 2] = 0.0
    torques(
        jac, qvel, feet, ref, shift, t, t_lo, flight, kp_s, kd_s, stance, f, dof, limit, tau,
        foot_ref,
    )  # fmt: skip
    if with_compensation:
        compensate(tau, qvel, dof, damping, friction, friction_speed, limit)


@njit(cache=True)
def sway(
    phase: np.ndarray,
    mid_swing: float,
    period: float,
    amplitude: float,
    signs: np.ndarray,
    rot: np.ndarray,
    out: np.ndarray,
) -> None:
    """The body sway's offset, velocity and acceleration (rows of ``out``), world frame.

    Leg i contributes -sway * (fore-aft sign, side sign) * w(phase), w = (1 + cos 2 pi
    (phase - mid-swing)) / 2, with its analytic derivatives (docs/control.md).
    """
    omega = 2 * math.pi / period
    sx0 = sx1 = sx2 = sy0 = sy1 = sy2 = 0.0
    for i in range(4):
        angle = 2 * math.pi * (phase[i] - mid_swing)
        c = math.cos(angle)
        w = 0.5 * (1 + c)
        dw = -0.5 * omega * math.sin(angle)
        ddw = -0.5 * omega**2 * c
        sx0 += signs[i, 0] * w
        sx1 += signs[i, 0] * dw
        sx2 += signs[i, 0] * ddw
        sy0 += signs[i, 1] * w
        sy1 += signs[i, 1] * dw
        sy2 += signs[i, 1] * ddw
    yaw = math.atan2(rot[1, 0], rot[0, 0])
    c, s = math.cos(yaw), math.sin(yaw)
    for row, sx, sy in ((0, sx0, sy0), (1, sx1, sy1), (2, sx2, sy2)):
        x = -amplitude * sx
        y = -amplitude * sy
        out[row, 0], out[row, 1] = c * x - s * y, s * x + c * y


# --- The ground of a terrain, per point (quadsim.terrain.Terrain's formulas) -----------------

FLAT, SLOPE, STAIRS, FIELD = 0, 1, 2, 3
"""Terrain kinds in ``tp[0]`` (:meth:`quadsim.terrain.Terrain.kernel_params`)."""


@njit(cache=True)
def ground_height(tp: np.ndarray, field: np.ndarray, x: float, y: float) -> float:
    """Ground height under (x, y) [m]: ``Terrain.height`` for one point.

    ``tp``: (kind, run_in, length, tan(angle), base, flat extent, steps, rise, run, stairs'
    end, cell, half width, edge margin) as ``Terrain.kernel_params`` packs them.
    """
    kind = int(tp[0])
    if kind == SLOPE:
        run_in, length = tp[1], tp[2]
        along = min(max(x - run_in, 0.0), length)
        z = tp[4] + along * tp[3] + 0.0 * y
        return z if (x <= run_in + length + tp[5]) and (x >= -tp[5]) else 0.0
    if kind == STAIRS:
        k = np.floor((x - tp[1]) / tp[8]) + 1
        top = min(max(k, 0.0), tp[6]) * tp[7]
        return (top if x <= tp[9] else 0.0) + 0.0 * y
    if kind == FIELD:
        ny, nx = field.shape
        u = (x - tp[1]) / tp[10]
        v = (y + tp[11]) / tp[10]
        if not math.isfinite(u):
            u = -1.0
        if not math.isfinite(v):
            v = -1.0
        inside = (u >= 0) and (u <= nx - 1) and (v >= 0) and (v <= ny - 1)
        u = min(max(u, 0.0), nx - 1 - 1e-9)
        v = min(max(v, 0.0), ny - 1 - 1e-9)
        i, j = int(math.floor(v)), int(math.floor(u))
        fu, fv = u - j, v - i
        h00, h01 = field[i, j], field[i, j + 1]
        h10, h11 = field[i + 1, j], field[i + 1, j + 1]
        if fu >= fv:  # MuJoCo splits each cell along the diagonal (0,0)-(1,1)
            z = h00 + fu * (h01 - h00) + fv * (h11 - h01)
        else:
            z = h00 + fv * (h10 - h00) + fu * (h11 - h10)
        return z if inside else 0.0
    return 0.0


@njit(cache=True)
def ground_normal(tp: np.ndarray, field: np.ndarray, x: float, y: float, out: np.ndarray) -> None:
    """The unit ground normal at (x, y) into ``out`` (3,): ``Terrain.normals`` for one point."""
    out[0], out[1], out[2] = 0.0, 0.0, 1.0
    kind = int(tp[0])
    if kind == FLAT or kind == STAIRS:
        return
    d = 0.01
    h0 = ground_height(tp, field, x + d, y)
    h1 = ground_height(tp, field, x - d, y)
    h2 = ground_height(tp, field, x, y + d)
    h3 = ground_height(tp, field, x, y - d)
    n0 = -(h0 - h1) / (2 * d)
    n1 = -(h2 - h3) / (2 * d)
    norm = math.sqrt(n0 * n0 + n1 * n1 + 1.0)
    out[0], out[1], out[2] = n0 / norm, n1 / norm, 1.0 / norm


@njit(cache=True)
def safe_x(tp: np.ndarray, x: float, foot_radius: float, side: np.ndarray, i: int) -> float:
    """A foothold's x moved off a stair's edge (``Terrain.safe_x`` for one point).

    The side ``side[i]`` the foothold keeps is updated in place.
    """
    if int(tp[0]) != STAIRS:
        return x
    margin = foot_radius + tp[12]
    k = min(max(float(np.round((x - tp[1]) / tp[8])), 0.0), tp[6] - 1)
    edge = tp[1] + k * tp[8]
    near = abs(x - edge) < margin
    nearest = 1.0 if x >= edge else -1.0
    if near and side[i] == 0:
        side[i] = nearest
    chosen = nearest if side[i] == 0 else side[i]
    return edge + chosen * margin if near else x


@njit(cache=True)
def on_ground(
    tp: np.ndarray, field: np.ndarray, footholds: np.ndarray, side: np.ndarray, foot_radius: float
) -> None:
    """Footholds (foot centres) put on the ground under them, in place.

    Off a stair's edge (:func:`safe_x`), the foot's radius off the ground along the normal.
    """
    n = np.empty(3)
    for i in range(4):
        x = safe_x(tp, footholds[i, 0], foot_radius, side, i)
        footholds[i, 0] = x
        z = ground_height(tp, field, x, footholds[i, 1])
        ground_normal(tp, field, x, footholds[i, 1], n)
        footholds[i, 2] = z + foot_radius / n[2]


@njit(cache=True)
def ground_targets(
    tp: np.ndarray,
    field: np.ndarray,
    qpos: np.ndarray,
    rot: np.ndarray,
    hips: np.ndarray,
    ground: np.ndarray,
    stance: np.ndarray,
    footholds: np.ndarray,
    foot_radius: float,
    front: np.ndarray,
    span: float,
) -> tuple[float, float]:
    """Level and pitch of the ground the legs must reach [m, rad].

    Each leg's is the lowest of: where its foot last stood, the ground under its hip, and
    (swinging) its foothold; the lower leg of each pair (``front``: the front legs) sets the
    pair's.
    """
    lo_front = math.inf
    lo_rear = math.inf
    for i in range(4):
        hx = qpos[0] + (hips[i, 0] * rot[0, 0] + hips[i, 1] * rot[0, 1] + hips[i, 2] * rot[0, 2])
        hy = qpos[1] + (hips[i, 0] * rot[1, 0] + hips[i, 1] * rot[1, 1] + hips[i, 2] * rot[1, 2])
        reach = min(ground[i], ground_height(tp, field, hx, hy))
        if not stance[i]:
            reach = min(reach, footholds[i, 2] - foot_radius)
        if front[i]:
            lo_front = min(lo_front, reach)
        else:
            lo_rear = min(lo_rear, reach)
    return 0.5 * (lo_front + lo_rear), math.atan2(lo_front - lo_rear, span)


@njit(cache=True)
def follow_ground(
    tp: np.ndarray,
    field: np.ndarray,
    qpos: np.ndarray,
    rot: np.ndarray,
    hips: np.ndarray,
    ground: np.ndarray,
    stance: np.ndarray,
    was_stance: np.ndarray,
    feet: np.ndarray,
    footholds: np.ndarray,
    foot_radius: float,
    front: np.ndarray,
    span: float,
    filter_time: float,
    dt: float,
    level: np.ndarray,
    tilt: np.ndarray,
    p_ref: np.ndarray,
    r_des: np.ndarray,
    rates: np.ndarray,
) -> bool:
    """Move the height and pitch references with the ground (critically damped filters).

    ``rates`` gets the height reference's rate and acceleration [m/s, m/s^2]; ``r_des`` the
    pitched attitude. Returns whether a foot touched down since the last tick (its friction
    pyramid then turns onto the ground's normal, in Python).
    """
    for i in range(4):
        if stance[i]:
            ground[i] = feet[i, 2] - foot_radius
    lvl, pitch = ground_targets(
        tp, field, qpos, rot, hips, ground, stance, footholds, foot_radius, front, span
    )
    w = 1.0 / filter_time
    level[2] = w * w * (lvl - level[0]) - 2.0 * w * level[1]
    level[1] += dt * level[2]
    level[0] += dt * level[1]
    tilt[1] += dt * (w * w * (pitch - tilt[0]) - 2.0 * w * tilt[1])
    tilt[0] += dt * tilt[1]
    p_ref[2] += level[0]
    pitch_rotation(tilt[0], r_des)
    landed = False
    for i in range(4):
        if stance[i] and not was_stance[i]:
            landed = True
        was_stance[i] = stance[i]
    rates[0], rates[1] = level[1], level[2]
    return landed


@njit(cache=True)
def pitch_rotation(pitch: float, out: np.ndarray) -> None:
    """Rotation about +y by -pitch into ``out`` (3, 3): the nose up by ``pitch`` [rad]."""
    c, s = math.cos(pitch), math.sin(pitch)
    out[0, 0], out[0, 1], out[0, 2] = c, 0.0, -s
    out[1, 0], out[1, 1], out[1, 2] = 0.0, 1.0, 0.0
    out[2, 0], out[2, 1], out[2, 2] = s, 0.0, c


# --- The paper's eq. 9 for one leg, compiled ---------------------------------------------------


@njit(cache=True)
def _axis_rot(a: np.ndarray, t: float, out: np.ndarray) -> None:
    """Rotation by ``t`` about the unit axis ``a`` (Rodrigues), into ``out`` (3, 3)."""
    c, s = math.cos(t), math.sin(t)
    v = 1.0 - c
    x, y, z = a[0], a[1], a[2]
    out[0, 0], out[0, 1], out[0, 2] = c + x * x * v, x * y * v - z * s, x * z * v + y * s
    out[1, 0], out[1, 1], out[1, 2] = y * x * v + z * s, c + y * y * v, y * z * v - x * s
    out[2, 0], out[2, 1], out[2, 2] = z * x * v - y * s, z * y * v + x * s, c + z * z * v


@njit(cache=True)
def _matmul3(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    # Explicit loops: numba's @ needs SciPy's BLAS, which quadsim does not depend on.
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@njit(cache=True)
def _matmul3_t(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """The product a b^T, into out."""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[j, 0] + a[i, 1] * b[j, 1] + a[i, 2] * b[j, 2]


@njit(cache=True)
def _cross3(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def leg_inverse_dynamics(
    axes: np.ndarray,
    anchors: np.ndarray,
    com0: np.ndarray,
    frames: np.ndarray,
    ref: np.ndarray,
    mass: np.ndarray,
    inertia: np.ndarray,
    gravity: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    out: np.ndarray,
    com_out: np.ndarray,
) -> None:
    """T = H(q) qdd + C(q, qd) + G(q) of eq. 9 for each row of q, qd, qdd (n, 3), into out.

    ``com_out`` (n, 3) receives the leg's centre of mass (the links' CoMs weighted by their
    masses, eq. 8's r_0,i), hip frame; a (0, 3) array skips it.

    The chain at its zero pose (quadsim.kinematics.Chain): joint axes and anchors, each link's
    CoM (``com0``) and body frame (``frames``) in the hip frame, the joints' zero positions;
    masses, inertias about the CoMs in the body frames, gravity in the hip frame. The same
    terms as :class:`quadsim.dynamics.LegDynamics`: H of eq. 7, C from the Christoffel symbols
    of the exact dH/dq (quadsim.kinematics.link_jacobian_derivatives), G of eq. 8.
    """
    rot = np.empty((3, 3, 3))  # R(a_j, t_j)
    cum = np.empty((3, 3, 3))  # C_i = R_1 ... R_i
    z = np.empty((3, 3))  # joint axes
    o = np.empty((3, 3))  # joint origins
    c = np.empty((3, 3))  # link CoMs
    inert = np.empty((3, 3, 3))  # inertias in the hip frame
    jl = np.zeros((3, 3, 3))  # [link i, joint j, xyz]
    r = np.empty(3)
    tmp = np.empty(3)
    tmp2 = np.empty(3)
    dh = np.zeros((3, 3, 3))  # dH[a, b] / dq_k
    rb = np.empty((3, 3))
    rb2 = np.empty((3, 3))
    for n in range(q.shape[0]):
        for j in range(3):
            _axis_rot(axes[j], q[n, j] - ref[j], rot[j])
        cum[0] = rot[0]
        _matmul3(cum[0], rot[1], cum[1])
        _matmul3(cum[1], rot[2], cum[2])
        for k in range(3):
            z[0, k] = axes[0, k]
            o[0, k] = anchors[0, k]
        for i in (1, 2):
            for k in range(3):
                z[i, k] = (
                    cum[i - 1, k, 0] * axes[i, 0]
                    + cum[i - 1, k, 1] * axes[i, 1]
                    + cum[i - 1, k, 2] * axes[i, 2]
                )
        for i in (1, 2):
            for k in range(3):
                s = 0.0
                for m in range(3):
                    s += cum[i - 1, k, m] * (anchors[i, m] - anchors[i - 1, m])
                o[i, k] = o[i - 1, k] + s
        for i in range(3):
            for k in range(3):
                s = 0.0
                for m in range(3):
                    s += cum[i, k, m] * (com0[i, m] - anchors[i, m])
                c[i, k] = o[i, k] + s
            _matmul3(cum[i], frames[i], rb)
            _matmul3(rb, inertia[i], rb2)
            _matmul3_t(rb2, rb, inert[i])
        # J_L: column j of link i is z_j x (c_i - o_j), j <= i.
        jl[:, :, :] = 0.0
        for i in range(3):
            for j in range(i + 1):
                for k in range(3):
                    r[k] = c[i, k] - o[j, k]
                _cross3(z[j], r, tmp)
                jl[i, j] = tmp
        # H = sum_i m_i J_L^T J_L + J_A^T I_i J_A (J_A columns: z_j, j <= i).
        h = np.zeros((3, 3))
        for i in range(3):
            for a in range(i + 1):
                for b in range(i + 1):
                    s = 0.0
                    for k in range(3):
                        s += jl[i, a, k] * jl[i, b, k]
                    s *= mass[i]
                    rot_term = 0.0
                    for k in range(3):
                        for m in range(3):
                            rot_term += z[a, k] * inert[i, k, m] * z[b, m]
                    h[a, b] += s + rot_term
        # dH/dq_k from the exact derivatives of J_L and J_A (and of I_i with the link's turn).
        dh[:, :, :] = 0.0
        for i in range(3):
            for kk in range(i + 1):
                # d(J_L col j)/dq_k and d(z_j)/dq_k for j <= i.
                djl = np.zeros((3, 3))
                dza = np.zeros((3, 3))
                for j in range(i + 1):
                    if kk <= j:
                        for m in range(3):
                            r[m] = c[i, m] - o[j, m]
                        _cross3(z[j], r, tmp)
                        _cross3(z[kk], tmp, tmp2)
                    else:
                        for m in range(3):
                            r[m] = c[i, m] - o[kk, m]
                        _cross3(z[kk], r, tmp)
                        _cross3(z[j], tmp, tmp2)
                    djl[j] = tmp2
                    if kk < j:
                        _cross3(z[kk], z[j], tmp)
                        dza[j] = tmp
                # dI_i/dq_k = [w] I - I [w], w = z_k.
                w = z[kk]
                di = np.empty((3, 3))
                for a in range(3):
                    for b in range(3):
                        s = 0.0
                        for m in range(3):
                            # ([w] I)[a, b] - (I [w])[a, b]
                            wx_am = 0.0
                            if a == 0:
                                wx_am = (0.0, -w[2], w[1])[m]
                            elif a == 1:
                                wx_am = (w[2], 0.0, -w[0])[m]
                            else:
                                wx_am = (-w[1], w[0], 0.0)[m]
                            if m == 0:
                                wx_mb = (0.0, -w[2], w[1])[b]
                            elif m == 1:
                                wx_mb = (w[2], 0.0, -w[0])[b]
                            else:
                                wx_mb = (-w[1], w[0], 0.0)[b]
                            s += wx_am * inert[i, m, b] - inert[i, a, m] * wx_mb
                        di[a, b] = s
                for a in range(i + 1):
                    for b in range(i + 1):
                        s = 0.0
                        for m in range(3):
                            s += djl[a, m] * jl[i, b, m] + jl[i, a, m] * djl[b, m]
                        s *= mass[i]
                        for m in range(3):
                            for p in range(3):
                                s += (
                                    dza[a, m] * inert[i, m, p] * z[b, p]
                                    + z[a, m] * inert[i, m, p] * dza[b, p]
                                    + z[a, m] * di[m, p] * z[b, p]
                                )
                        dh[a, b, kk] += s
        for a in range(3):
            s = 0.0
            for b in range(3):
                s += h[a, b] * qdd[n, b]
            # Christoffel symbols of the first kind: 0.5 (dH_ab/dq_k + dH_ak/dq_b - dH_bk/dq_a).
            for b in range(3):
                for k in range(3):
                    s += 0.5 * (dh[a, b, k] + dh[a, k, b] - dh[b, k, a]) * qd[n, b] * qd[n, k]
            # Gravity: -sum_i m_i g . J_L^(i)[:, a].
            for i in range(3):
                s -= mass[i] * (
                    gravity[0] * jl[i, a, 0] + gravity[1] * jl[i, a, 1] + gravity[2] * jl[i, a, 2]
                )
            out[n, a] = s
        if com_out.shape[0]:
            total = mass[0] + mass[1] + mass[2]
            for k in range(3):
                com_out[n, k] = (mass[0] * c[0, k] + mass[1] * c[1, k] + mass[2] * c[2, k]) / total


@njit(cache=True)
def gradient(f: np.ndarray, h: float, out: np.ndarray) -> None:
    """numpy.gradient(f, h, axis=0) of an (n, m) array, n >= 2, into out.

    Central differences inside, one-sided at the ends: numpy's arithmetic, its numbers.
    """
    n = f.shape[0]
    for j in range(f.shape[1]):
        out[0, j] = (f[1, j] - f[0, j]) / h
        out[n - 1, j] = (f[n - 1, j] - f[n - 2, j]) / h
        for i in range(1, n - 1):
            out[i, j] = (f[i + 1, j] - f[i - 1, j]) / (2.0 * h)


@njit(cache=True)
def swing_terms(
    axes: np.ndarray,
    anchors: np.ndarray,
    com0: np.ndarray,
    frames: np.ndarray,
    ref: np.ndarray,
    mass: np.ndarray,
    inertia: np.ndarray,
    gravity: np.ndarray,
    rotor: np.ndarray,
    q: np.ndarray,
    h: float,
    qd: np.ndarray,
    tau: np.ndarray,
    com: np.ndarray,
    com_acc: np.ndarray,
) -> None:
    """A swing plan's rates, eq. 9 torques and leg CoM path from its joint path q (n, 3).

    qd and qdd by :func:`gradient` (as numpy.gradient), tau = eq. 9 + rotor qdd, the leg's
    CoM (hip frame) and its second difference, all sampled every ``h`` seconds.
    """
    qdd = np.empty_like(q)
    gradient(q, h, qd)
    gradient(qd, h, qdd)
    leg_inverse_dynamics(
        axes, anchors, com0, frames, ref, mass, inertia, gravity, q, qd, qdd, tau, com
    )
    for i in range(q.shape[0]):
        for j in range(3):
            tau[i, j] += rotor[j] * qdd[i, j]
    vel = np.empty_like(com)
    gradient(com, h, vel)
    gradient(vel, h, com_acc)


# --- The closed loop's chunk (quadsim.control.compiled) --------------------------------------
# Here, not in compiled.py, so that Numba's cache, which checks only the file of the function
# it caches, recompiles it whenever a kernel it calls changes.

DONE, LIFT, DIVERGED, QP_FAILED, LANDED = 0, 1, 2, 3, 4
"""Why :func:`run_ticks` returned: the span is done, a leg lifts off (plan it, then resume),
the accelerations became non-finite, the stance QP failed more than ``max_failures``
times, a foot touched down on a terrain (turn its friction pyramid, then resume)."""
QP_EXITFLAG = 8
"""Index of ``DAQPResult.exitflag`` in the result buffer read as int32 (after two pointers
and two doubles)."""


@njit(cache=True, nogil=True)
def run_ticks(
    step, step1, step2, quadprog, m, d, qp_problem, qp_result,
    k, stop, start, t_offset, sub, dt, stage, record,
    cmd_v, cmd_a, stepping_at, z_ref, vz_ref, az_ref, planned,
    sensordata, qpos, qvel, qacc, xmat, subtree_com, site_xpos, cdof, ctrl, act_state,
    xfrc, push_tick, push_force,
    touch_adr, sites, v_avg, v_alpha, pf, touch, state, t_lift, t_lo, t_contact, t_seek, p1,
    flight, period, ramp, contact_force, tolerance, stance, scale, lifting, start_time,
    offsets, phase,
    table, touchdown_speed, ref, trunk, r_des, p_ref, cmd, ctl_dt, pos_limit, sway_state,
    gains, mass, gravity, inertia, hips, leg_mass, wrench_out, weight, regularisation,
    smoothing, f, force_min, force_max, qp_a, qp_h, qp_g, upper, lower, sense,
    sway_amp, mid_swing, signs,
    stance_half, neutral, foothold_k, foothold_max, foot_radius, footholds_out,
    shift, jac, kp_s, kd_s, dof, limit, tau, foot_ref, with_compensation, damping, friction,
    friction_speed, jac_roots, jac_chains, jac_len,
    actuators, drives, inv_ratio, u_max, hot, thermal, temp_adr, ambient, alpha, base,
    drive_cmd, drive_temp,
    sens, tick_stance, tick_phase, tick_foot, tick_cmd, tick_temp, qp_x, qp_flags, qp_status,
    on_terrain, tp, field, ground, was_stance, front, span, filter_time, level, tilt, rates,
    z_ref_flat, edge_side, max_failures,
):  # fmt: skip
    """Step from step ``k`` to ``stop`` with the model controller, a tick every ``sub`` steps.

    Mirrors ``ModelController.compute`` and the loop of ``quadsim.control.loop.run``
    (and its settling when ``record`` is False; the time of step k is ``(k + t_offset) dt``).
    ``stage``: 0 a new tick; 1 its step1 and ground following ran (a touchdown's friction
    pyramid was turned in Python); 2 its ``tick_front`` ran too (a lift-off was planned).
    ``qp_status`` holds (failures, last exit flag, the first failure's step index, valid once
    a failure is counted). Returns (the step reached, the tick's index in the span, why:
    DONE, LIFT, LANDED, DIVERGED, QP_FAILED, the legs lifting off).
    """
    while k < stop:
        tick = (k - start) // sub
        t = (k + t_offset) * dt
        stepping = stepping_at[tick] if planned else t >= start_time
        if stage == 0:
            step1(m, d)
            cmd[0] = cmd_v[tick]
            cmd[1] = cmd_a[tick]
            if planned:
                p_ref[2] = z_ref[tick]
                cmd[2] = vz_ref[tick]
                cmd[3] = az_ref[tick]
            else:
                cmd[2] = 0.0
                cmd[3] = 0.0
            stage = 1
            if on_terrain:
                for i in range(4):
                    for a in range(3):
                        pf[i, a] = site_xpos[sites[i], a]
                if not planned:
                    p_ref[2] = z_ref_flat
                landed = follow_ground(
                    tp, field, qpos, xmat[trunk].reshape(3, 3), hips, ground, stance,
                    was_stance, pf, footholds_out, foot_radius, front, span, filter_time,
                    ctl_dt, level, tilt, p_ref, r_des, rates,
                )  # fmt: skip
                if landed:
                    return k, tick, LANDED, 0
        if stage == 1:
            if on_terrain:
                cmd[2] += rates[0]
                cmd[3] += rates[1]
            n_lift = tick_front(
                t, sensordata, touch_adr, site_xpos, sites, qvel, v_avg, v_alpha, pf, touch,
                state, t_lift, t_lo, t_contact, t_seek, p1, flight, period, ramp,
                contact_force, tolerance, stance, scale, lifting, stepping, start_time,
                offsets, phase,
            )  # fmt: skip
            stage = 2
            if n_lift > 0:
                return k, tick, LIFT, n_lift
        stage = 0
        if sway_amp > 0 and t >= start_time:
            sway(phase, mid_swing, period, sway_amp, signs, xmat[trunk].reshape(3, 3), sway_state)
        tick_middle(
            t, table, t_lo, flight, state, t_seek, p1, touchdown_speed, ref, qpos, qvel, xmat,
            subtree_com, trunk, r_des, p_ref, cmd, ctl_dt, pos_limit, sway_state, gains, mass,
            gravity, inertia, stance, hips, leg_mass, wrench_out, pf, weight, regularisation,
            smoothing, f, scale, force_min, force_max, qp_a, qp_h, qp_g, upper, lower, sense,
        )  # fmt: skip
        quadprog(qp_result, qp_problem, 0)
        exitflag = qp_flags[QP_EXITFLAG]
        if exitflag < 1:
            # ForceQP.solve_prepared: keep the last forces; too many failures end the run.
            if qp_status[0] == 0:
                qp_status[2] = k + t_offset
            qp_status[0] += 1
            qp_status[1] = exitflag
            if qp_status[0] > max_failures:
                return k, tick, QP_FAILED, 0
        else:
            for i in range(f.shape[0]):
                f[i] = qp_x[i]
        if on_terrain:
            footholds(
                qpos[0:3], math.atan2(xmat[trunk, 3], xmat[trunk, 0]), v_avg, cmd[0], t, t_lo,
                flight, stance_half, neutral, foothold_k, foothold_max, foot_radius,
                footholds_out,
            )  # fmt: skip
            on_ground(tp, field, footholds_out, edge_side, foot_radius)
        flat = not on_terrain
        tick_back(
            t, flat, qpos, xmat, trunk, v_avg, cmd[0], t_lo, flight, stance_half,
            neutral, foothold_k, foothold_max, foot_radius, footholds_out, p1, flat, shift,
            jac, qvel, pf, ref, kp_s, kd_s, stance, f, dof, limit, tau, foot_ref,
            with_compensation, damping, friction, friction_speed, cdof, subtree_com,
            site_xpos, sites, jac_roots, jac_chains, jac_len,
        )  # fmt: skip
        if drives:
            # quadsim.drives.dcmotor.Driver: the current command, clamped, R(T)/R-compensated.
            for j in range(tau.shape[0]):
                u = tau[j] * inv_ratio[j]
                if u < -u_max[j]:
                    u = -u_max[j]
                elif u > u_max[j]:
                    u = u_max[j]
                drive_cmd[j] = u
                ctrl[actuators[j]] = u
            if hot:
                for i in range(thermal.shape[0]):
                    rise = act_state[temp_adr[i]]
                    drive_temp[i] = ambient[i] + rise
                    j = thermal[i]
                    ctrl[actuators[j]] = drive_cmd[j] * (base[i] + alpha[i] * rise)
        else:
            for j in range(tau.shape[0]):
                ctrl[actuators[j]] = tau[j]
        if record and push_tick >= 0:
            if (k + t_offset) // sub == push_tick:
                for a in range(3):
                    xfrc[trunk, a] = push_force[a]
            elif (k + t_offset) // sub == push_tick + 1:
                for a in range(3):
                    xfrc[trunk, a] = 0.0
        step2(m, d)
        row = k - start
        if record:
            sens[row] = sensordata
            tick_stance[tick] = stance
            tick_phase[tick] = phase
            tick_foot[tick] = foot_ref
            if drives:
                tick_cmd[tick] = drive_cmd
                if hot:
                    for i in range(thermal.shape[0]):
                        tick_temp[tick, thermal[i]] = drive_temp[i]
        k += 1
        more = min(sub - 1, stop - k)
        for _ in range(more):
            step(m, d)
            row += 1
            if record:
                sens[row] = sensordata
        k += more
        total = 0.0
        for i in range(qacc.shape[0]):
            total += qacc[i]
        if not math.isfinite(total):
            return k, tick + 1, DIVERGED, 0
    return k, (k - start + sub - 1) // sub, DONE, 0
