"""The Lagrange leg model (quadsim.dynamics) against MuJoCo and against physics it must obey.

Reference numbers come from the fixed-trunk model with constraints, armature and damping off,
so that MuJoCo's mass matrix, bias forces and inverse dynamics are the rigid-body terms alone.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from quadsim import kinematics as kin
from quadsim import sim
from quadsim.dynamics import LINKS, LegDynamics, LinkInertials, fixed_trunk_model
from quadsim.errors import ConfigError
from quadsim.model import load_scene
from quadsim.params import JOINT_ROLES, LEGS

N_SAMPLES = 200
REL_TOL = 1e-8
_DSBL = mujoco.mjtDisableBit


def _dofs(model: mujoco.MjModel, leg: str) -> np.ndarray:
    return np.array([model.joint(f"{leg}_{r}").dofadr[0] for r in JOINT_ROLES])


def _rigid(model: mujoco.MjModel) -> mujoco.MjModel:
    """Switch off everything that is not rigid-body dynamics (in place)."""
    model.opt.disableflags |= _DSBL.mjDSBL_CONSTRAINT
    model.dof_armature[:] = 0.0
    model.dof_damping[:] = 0.0
    model.dof_frictionloss[:] = 0.0
    model.jnt_stiffness[:] = 0.0
    return model


def _perturb_inertials(model: mujoco.MjModel, rng: np.random.Generator) -> mujoco.MjModel:
    """Off-centre CoMs, tilted principal axes and other masses for every leg link (in place).

    The committed links are nearly symmetric (CoM on the link axis, diagonal inertia); this
    exercises the off-diagonal terms and the body_iquat rotation of LinkInertials. The compiler
    flags bodies whose inertial frame equals the body frame (body_sameframe) and MuJoCo then
    skips ipos/iquat, so the flag is cleared for the edited bodies.
    """
    for leg in LEGS:
        for link in LINKS:
            b = model.body(f"{leg}_{link}").id
            model.body_mass[b] *= rng.uniform(0.5, 1.5)
            model.body_ipos[b] += rng.uniform(-0.03, 0.03, 3)
            quat = rng.normal(size=4)
            model.body_iquat[b] = quat / np.linalg.norm(quat)
            model.body_inertia[b] *= rng.uniform(0.8, 1.2, 3)
            model.body_sameframe[b] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE
    return model


@pytest.fixture(scope="module")
def models() -> dict[str, mujoco.MjModel]:
    return {
        "committed": _rigid(fixed_trunk_model()),
        "perturbed": _perturb_inertials(_rigid(fixed_trunk_model()), np.random.default_rng(11)),
    }


def _random_state(model: mujoco.MjModel, rng: np.random.Generator, n: int):
    q = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1], size=(n, model.nq))
    qd = rng.normal(0.0, 5.0, size=(n, model.nv))  # [rad/s]
    qdd = rng.normal(0.0, 100.0, size=(n, model.nv))  # [rad/s^2]
    return q, qd, qdd


@pytest.fixture(scope="module")
def reference(models):
    """MuJoCo's M, bias at rest (gravity), bias and inverse dynamics at 200 random states."""
    out = {}
    for name, model in models.items():
        rng = np.random.default_rng(12)
        q, qd, qdd = _random_state(model, rng, N_SAMPLES)
        data = mujoco.MjData(model)
        mass = np.zeros((N_SAMPLES, model.nv, model.nv))
        grav, bias, inv = (np.zeros((N_SAMPLES, model.nv)) for _ in range(3))
        for s in range(N_SAMPLES):
            data.qpos[:] = q[s]
            data.qvel[:] = 0.0
            mujoco.mj_forward(model, data)
            grav[s] = data.qfrc_bias
            data.qvel[:] = qd[s]
            mujoco.mj_forward(model, data)
            mujoco.mj_fullM(model, data, mass[s])
            bias[s] = data.qfrc_bias
            data.qacc[:] = qdd[s]
            mujoco.mj_inverse(model, data)
            inv[s] = data.qfrc_inverse
        out[name] = dict(q=q, qd=qd, qdd=qdd, mass=mass, grav=grav, bias=bias, inv=inv)
    return out


def _max_rel(ours: np.ndarray, ref: np.ndarray) -> float:
    """Largest per-sample relative error ||ours - ref|| / ||ref|| (norm over the last axes)."""
    axes = tuple(range(1, ref.ndim))
    err = np.sqrt(np.sum((ours - ref) ** 2, axis=axes))
    return float(np.max(err / np.sqrt(np.sum(ref**2, axis=axes))))


VARIANTS = ("committed", "perturbed")


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("leg", LEGS)
def test_mass_matrix_matches_mj_fullm(models, reference, variant, leg):
    model, ref = models[variant], reference[variant]
    dofs = _dofs(model, leg)
    dyn = LegDynamics.from_model(model, leg)
    h = dyn.mass_matrix(ref["q"][:, dofs])
    assert _max_rel(h, ref["mass"][:, dofs][:, :, dofs]) <= REL_TOL
    np.testing.assert_allclose(h, np.swapaxes(h, -1, -2), rtol=0, atol=1e-15 * np.max(h))
    assert np.all(np.linalg.eigvalsh(h) > 0)


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("leg", LEGS)
def test_gravity_and_velocity_terms_match_qfrc_bias(models, reference, variant, leg):
    model, ref = models[variant], reference[variant]
    dofs = _dofs(model, leg)
    dyn = LegDynamics.from_model(model, leg)
    q, qd = ref["q"][:, dofs], ref["qd"][:, dofs]
    grav = ref["grav"][:, dofs]
    assert _max_rel(dyn.gravity(q), grav) <= REL_TOL
    # The velocity term alone: MuJoCo's bias minus its bias at rest.
    assert _max_rel(dyn.coriolis(q, qd), ref["bias"][:, dofs] - grav) <= REL_TOL
    assert _max_rel(dyn.bias(q, qd), ref["bias"][:, dofs]) <= REL_TOL


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("leg", LEGS)
def test_inverse_dynamics_matches_mj_inverse(models, reference, variant, leg):
    model, ref = models[variant], reference[variant]
    dofs = _dofs(model, leg)
    dyn = LegDynamics.from_model(model, leg)
    torque = dyn.inverse_dynamics(ref["q"][:, dofs], ref["qd"][:, dofs], ref["qdd"][:, dofs])
    assert _max_rel(torque, ref["inv"][:, dofs]) <= REL_TOL


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("leg", LEGS)
def test_compiled_inverse_dynamics_matches_mj_inverse_and_numpy(models, reference, variant, leg):
    model, ref = models[variant], reference[variant]
    dofs = _dofs(model, leg)
    dyn = LegDynamics.from_model(model, leg)
    q, qd, qdd = ref["q"][:, dofs], ref["qd"][:, dofs], ref["qdd"][:, dofs]
    compiled = dyn.inverse_dynamics_compiled(q, qd, qdd)
    assert _max_rel(compiled, ref["inv"][:, dofs]) <= REL_TOL
    assert _max_rel(compiled, dyn.inverse_dynamics(q, qd, qdd)) <= 1e-12


@pytest.mark.parametrize("leg", LEGS)
def test_paper_h_and_christoffel_give_the_same_velocity_term(models, leg):
    dyn = LegDynamics.from_model(models["perturbed"], leg)
    rng = np.random.default_rng(13)
    q, qd = rng.uniform(-1.5, 1.5, (N_SAMPLES, 3)), rng.normal(0, 5, (N_SAMPLES, 3))
    c = dyn.christoffel(q)
    np.testing.assert_allclose(c, np.swapaxes(c, -1, -2), rtol=0, atol=1e-16)
    h = dyn.paper_h(q)
    assert np.max(np.abs(h - np.swapaxes(h, -1, -2))) > 1e-3 * np.max(np.abs(h))  # not symmetric
    paper = np.einsum("...ijk,...j,...k->...i", h, qd, qd)
    assert _max_rel(paper, dyn.coriolis(q, qd)) <= 1e-12


@pytest.mark.parametrize("leg", LEGS)
def test_mass_matrix_derivative_is_exact(models, leg):
    dyn = LegDynamics.from_model(models["perturbed"], leg)
    rng = np.random.default_rng(14)
    q = rng.uniform(-1.5, 1.5, (N_SAMPLES, 3))
    dh = dyn.mass_matrix_derivative(q)
    step = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = step
        fd = (dyn.mass_matrix(q + e) - dyn.mass_matrix(q - e)) / (2 * step)
        assert np.max(np.abs(dh[..., k] - fd)) / np.max(np.abs(dh)) <= REL_TOL


@pytest.mark.parametrize("leg", LEGS)
def test_hdot_minus_2c_is_skew_symmetric(models, leg):
    # Passivity: with C_ij = sum_k c_ijk qd_k, qd^T (dH/dt - 2C) qd = 0 for every qd.
    dyn = LegDynamics.from_model(models["perturbed"], leg)
    rng = np.random.default_rng(15)
    q, qd = rng.uniform(-1.5, 1.5, (N_SAMPLES, 3)), rng.normal(0, 5, (N_SAMPLES, 3))
    h_dot = np.einsum("...ijk,...k->...ij", dyn.mass_matrix_derivative(q), qd)
    n = h_dot - 2 * np.einsum("...ijk,...k->...ij", dyn.christoffel(q), qd)
    assert np.max(np.abs(n + np.swapaxes(n, -1, -2))) <= 1e-12 * np.max(np.abs(h_dot))


def test_gravity_sign_holds_a_swung_leg_up(models):
    # Thigh swung backward (hip +0.5 rad, foot behind): gravity pulls it back down (negative
    # hip direction), so the holding torque G_hip is positive; symmetric for a forward swing.
    dyn = LegDynamics.from_model(models["committed"], "FL")
    assert dyn.gravity(np.array([0.0, 0.5, 0.0]))[1] > 0
    assert dyn.gravity(np.array([0.0, -0.5, 0.0]))[1] < 0
    # Hanging straight down with the CoMs on the link axes, nothing needs holding at hip/knee.
    np.testing.assert_allclose(dyn.gravity(np.zeros(3))[1:], 0.0, atol=1e-15)
    assert np.allclose(dyn.gravity_vector, [0.0, 0.0, -9.81])


@pytest.mark.parametrize("variant", VARIANTS)
def test_energies_match_mujoco(models, variant):
    model = models[variant]
    data = mujoco.MjData(model)
    dyns = [LegDynamics.from_model(model, leg) for leg in LEGS]
    rng = np.random.default_rng(16)
    q, qd, _ = _random_state(model, rng, 50)
    flags = model.opt.enableflags
    model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    try:
        data.qpos[:] = 0.0
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        ep0 = data.energy[0]
        for s in range(len(q)):
            data.qpos[:], data.qvel[:] = q[s], qd[s]
            mujoco.mj_forward(model, data)
            ek = ep = 0.0
            for d in dyns:
                dofs = _dofs(model, d.geometry.name)
                ek += d.kinetic_energy(q[s, dofs], qd[s, dofs])
                ep += d.potential_energy(q[s, dofs]) - d.potential_energy(np.zeros(3))
            assert ek == pytest.approx(data.energy[1], rel=REL_TOL)
            assert ep == pytest.approx(data.energy[0] - ep0, rel=REL_TOL, abs=1e-12)
    finally:
        model.opt.enableflags = flags


@pytest.mark.parametrize("leg", LEGS)
def test_kinetic_energy_is_half_qd_h_qd(models, leg):
    dyn = LegDynamics.from_model(models["perturbed"], leg)
    rng = np.random.default_rng(17)
    q, qd = rng.uniform(-1.5, 1.5, (N_SAMPLES, 3)), rng.normal(0, 5, (N_SAMPLES, 3))
    quad = 0.5 * np.einsum("...i,...ij,...j->...", qd, dyn.mass_matrix(q), qd)
    np.testing.assert_allclose(dyn.kinetic_energy(q, qd), quad, rtol=1e-12)


def _rk4_passive(dyn: LegDynamics, q: np.ndarray, qd: np.ndarray, dt: float, steps: int):
    """Integrate the unforced leg, qdd = H^-1 (-C - G), by classical RK4; return E(t)."""

    def deriv(x: np.ndarray) -> np.ndarray:
        pos, vel = x[..., :3], x[..., 3:]
        h, coriolis, gravity = dyn.equation_terms(pos, vel)
        acc = np.linalg.solve(h, (-coriolis - gravity)[..., None])[..., 0]
        return np.concatenate([vel, acc], axis=-1)

    def energy(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ek = dyn.kinetic_energy(x[..., :3], x[..., 3:])
        return ek, ek + dyn.potential_energy(x[..., :3])

    x = np.concatenate([q, qd], axis=-1)
    ek, e = energy(x)
    eks, es = [ek], [e]
    for _ in range(steps):
        k1 = deriv(x)
        k2 = deriv(x + 0.5 * dt * k1)
        k3 = deriv(x + 0.5 * dt * k2)
        k4 = deriv(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        ek, e = energy(x)
        eks.append(ek)
        es.append(e)
    return np.array(eks), np.array(es), x


def test_passive_swing_conserves_energy(models):
    # One leg (FR, perturbed inertials), 8 random states at once, swinging freely for 1 s
    # (2 s took 18-24 s and gave the same drifts: 2.5e-8 at 1 ms, 14x less than at 2 ms).
    dyn = LegDynamics.from_model(models["perturbed"], "FR")
    rng = np.random.default_rng(18)
    n = 8
    q0 = np.stack([rng.uniform(-0.8, 0.8, n), rng.uniform(-2, 2, n), rng.uniform(-2.7, 0, n)], -1)
    qd0 = rng.normal(0.0, 3.0, (n, 3))
    duration = 1.0
    drift = {}
    for dt in (1e-3, 2e-3):
        ek, e, x = _rk4_passive(dyn, q0, qd0, dt, round(duration / dt))
        # Relative to the energy that sloshes between E_K and E_P: a drift would be visible.
        drift[dt] = np.max(np.abs(e - e[0]), axis=0) / np.max(ek, axis=0)
        assert np.all(np.ptp(ek, axis=0) > 0.1 * np.max(ek, axis=0))  # the leg really swung
        assert np.all(np.isfinite(x))
    assert np.all(drift[1e-3] <= 1e-5), drift
    # The residual drift is RK4's own error (order 4: halving dt cuts it ~16x), not a model
    # inconsistency, which would leave a drift that does not shrink with the step.
    assert np.all(drift[2e-3] / drift[1e-3] > 8), drift


@pytest.mark.parametrize("leg", LEGS)
def test_power_balance(models, leg):
    # dE/dt = qd^T T along any motion: differentiate E along q(t) = q + qd t + qdd t^2 / 2.
    dyn = LegDynamics.from_model(models["perturbed"], leg)
    rng = np.random.default_rng(19)
    q, qd = rng.uniform(-1.5, 1.5, (N_SAMPLES, 3)), rng.normal(0, 5, (N_SAMPLES, 3))
    qdd = rng.normal(0, 100, (N_SAMPLES, 3))
    step = 1e-4  # [s]; the five-point stencil below errs by O(step^4)

    def energy(t: float) -> np.ndarray:
        pos, vel = q + qd * t + 0.5 * qdd * t**2, qd + qdd * t
        return dyn.kinetic_energy(pos, vel) + dyn.potential_energy(pos)

    de_dt = (8 * (energy(step) - energy(-step)) - (energy(2 * step) - energy(-2 * step))) / (
        12 * step
    )
    torque = dyn.inverse_dynamics(q, qd, qdd)
    power = np.sum(qd * torque, axis=-1)
    scale = np.sum(np.abs(qd * torque), axis=-1)
    assert np.max(np.abs(de_dt - power) / scale) <= 1e-9


def test_forward_dynamics_inverts_inverse_dynamics(models):
    dyn = LegDynamics.from_model(models["perturbed"], "RR")
    rng = np.random.default_rng(20)
    q, qd = rng.uniform(-1.5, 1.5, (N_SAMPLES, 3)), rng.normal(0, 5, (N_SAMPLES, 3))
    qdd = rng.normal(0, 100, (N_SAMPLES, 3))
    back = dyn.forward_dynamics(q, qd, dyn.inverse_dynamics(q, qd, qdd))
    assert _max_rel(back, qdd) <= 1e-10


def test_methods_are_vectorised(models):
    dyn = LegDynamics.from_model(models["perturbed"], "FR")
    rng = np.random.default_rng(21)
    q, qd, qdd = (rng.normal(size=(2, 5, 3)) for _ in range(3))
    torque = dyn.inverse_dynamics(q, qd, qdd)
    assert torque.shape == (2, 5, 3)
    assert dyn.christoffel(q).shape == (2, 5, 3, 3, 3)
    assert dyn.kinetic_energy(q, qd).shape == (2, 5)
    for idx in np.ndindex(2, 5):
        np.testing.assert_allclose(
            torque[idx], dyn.inverse_dynamics(q[idx], qd[idx], qdd[idx]), rtol=1e-14
        )
    # One configuration broadcast against many velocities.
    assert dyn.coriolis(q[0, 0], qd).shape == (2, 5, 3)


def test_link_inertials_rotate_the_principal_frame(models):
    model = models["perturbed"]
    links = LinkInertials.from_model(model, "RL")
    for i, link in enumerate(LINKS):
        body = model.body(f"RL_{link}")
        inertia = links.inertia[i]
        np.testing.assert_allclose(inertia, inertia.T, atol=1e-18)
        np.testing.assert_allclose(np.linalg.eigvalsh(inertia), np.sort(body.inertia), rtol=1e-12)
        assert np.max(np.abs(inertia - np.diag(np.diag(inertia)))) > 1e-6  # off-diagonal


def test_trunk_tilt_turns_gravity(models):
    # The trunk held tilted 0.3 rad about x: gravity in the hip frame turns with it.
    model = _rigid(fixed_trunk_model())
    angle = 0.3
    model.body_quat[model.body("trunk").id] = [np.cos(angle / 2), np.sin(angle / 2), 0, 0]
    data = mujoco.MjData(model)
    rng = np.random.default_rng(22)
    q = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1], model.nq)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    for leg in LEGS:
        dyn = LegDynamics.from_model(model, leg)
        g = 9.81
        np.testing.assert_allclose(
            dyn.gravity_vector, [0, -g * np.sin(angle), -g * np.cos(angle)], atol=1e-12
        )
        dofs = _dofs(model, leg)
        assert _max_rel(dyn.gravity(q[dofs])[None], data.qfrc_bias[dofs][None]) <= REL_TOL


def test_free_trunk_scene_gives_the_same_leg(models):
    scene, fixed = load_scene(), fixed_trunk_model()
    for leg in LEGS:
        a, b = LegDynamics.from_model(scene, leg), LegDynamics.from_model(fixed, leg)
        np.testing.assert_array_equal(a.links.inertia, b.links.inertia)
        np.testing.assert_array_equal(a.links.com, b.links.com)
        np.testing.assert_array_equal(a.gravity_vector, b.gravity_vector)
        np.testing.assert_array_equal(a.geometry.hip, b.geometry.hip)


def test_unknown_leg_lists_the_valid_legs(models):
    with pytest.raises(ConfigError, match="FL, FR, RL, RR"):
        LegDynamics.from_model(models["committed"], "XX")


def test_a_knee_that_is_not_a_pitch_joint_is_refused():
    model = fixed_trunk_model()
    model.jnt_axis[model.joint("FL_knee").id] = [0.0, 0.0, 1.0]
    with pytest.raises(ConfigError, match="FL_knee, the knee .* turns about"):
        LegDynamics.from_model(model, "FL")
    LegDynamics.from_model(model, "FR")  # the other legs are still fine


def test_fixed_trunk_model_hangs_the_trunk_in_the_air():
    scene, fixed = load_scene(), fixed_trunk_model()
    assert scene.nq - fixed.nq == 7 and fixed.nq == fixed.nv == 12
    trunk = fixed.body("trunk").id
    assert fixed.body_weldid[trunk] == 0  # welded to the world
    lift = fixed.body_pos[trunk, 2] - scene.body_pos[scene.body("trunk").id, 2]
    assert lift == pytest.approx(0.5)
    data = mujoco.MjData(fixed)
    mujoco.mj_forward(fixed, data)
    for leg in LEGS:
        assert data.site_xpos[fixed.site(f"{leg}_foot").id, 2] > 0.4
    assert fixed.nu == scene.nu and fixed.nsensor == scene.nsensor


# --- The paper's verification, made quantitative ---------------------------------------------

SERVO_DURATION = 2.0  # [s]
SERVO_FREQ = 1.5  # [Hz]
SERVO_PHASES = {"FL": np.pi / 2, "FR": -np.pi / 2, "RL": -np.pi / 2, "RR": np.pi / 2}
"""Diagonal pairs in phase, as in a trot; +-pi/2 starts every joint at rest at a turning point,
so the run starts on its reference without a transient."""


def _servo_reference(t: np.ndarray, phase: float) -> tuple[np.ndarray, np.ndarray]:
    """Joint targets (abduction, hip, knee) and their rates, inside the joint ranges."""
    w = 2 * np.pi * SERVO_FREQ
    s, c = np.sin(w * t + phase), np.cos(w * t + phase)
    q = np.stack([0.1 * s, 0.3 * s, -0.6 - 0.4 * s], axis=-1)
    qd = np.stack([0.1 * w * c, 0.3 * w * c, -0.4 * w * c], axis=-1)
    return q, qd


@pytest.fixture(scope="module")
def servo_run():
    """All legs follow a joint sinusoid with the trunk fixed, MuJoCo's mj_step as shipped.

    Each sample is one consistent state, the one mj_step starts from: the targets for t are
    set, mj_forward computes q, qd, qacc and the torque sensors at t, then mj_step advances.
    (After mj_step, qpos/qvel are at t + dt while qacc and sensordata still describe t; and a
    position servo whose target is one step stale reads kp * qd_ref * dt off, ~100 N m here.)
    The velocity change of the step gives the acceleration the integrator really applied.
    """
    model = fixed_trunk_model()
    data = mujoco.MjData(model)
    joints = [f"{leg}_{role}" for leg in LEGS for role in JOINT_ROLES]
    qadr = np.array([model.joint(j).qposadr[0] for j in joints])
    dadr = np.array([model.joint(j).dofadr[0] for j in joints])
    sensors = np.array([model.sensor(f"{j}_torque").adr[0] for j in joints])
    for leg in LEGS:
        q0, qd0 = _servo_reference(np.array(0.0), SERVO_PHASES[leg])
        data.qpos[qadr[_dofs(model, leg)]] = q0
        data.qvel[_dofs(model, leg)] = qd0
    steps = round(SERVO_DURATION / model.opt.timestep)
    log = {k: np.zeros((steps, len(joints))) for k in ("q", "qd", "qacc", "applied", "torque")}
    max_nefc = 0
    for s in range(steps):
        for leg in LEGS:
            target, _ = _servo_reference(np.array(data.time), SERVO_PHASES[leg])
            for role, value in zip(JOINT_ROLES, target, strict=True):
                data.actuator(f"{leg}_{role}").ctrl = value
        mujoco.mj_forward(model, data)
        max_nefc = max(max_nefc, data.nefc)
        log["q"][s] = data.qpos[qadr]
        log["qd"][s] = data.qvel[dadr]
        log["qacc"][s] = data.qacc[dadr]
        log["torque"][s] = data.sensordata[sensors]
        mujoco.mj_step(model, data)
        log["applied"][s] = (data.qvel[dadr] - log["qd"][s]) / model.opt.timestep
    return model, joints, log, max_nefc


def _drive_terms(model: mujoco.MjModel, dofs: np.ndarray, qd, qdd) -> np.ndarray:
    """Armature and damping torques, which MuJoCo adds and LegDynamics leaves out [N m]."""
    return model.dof_armature[dofs] * qdd + model.dof_damping[dofs] * qd


def test_servo_run_is_free_of_constraints(servo_run):
    # No contact and no active joint limit: otherwise the torque would not balance eq. 9.
    _, _, log, max_nefc = servo_run
    assert max_nefc == 0
    assert np.all(np.isfinite(log["q"]))


def _rel_rms(predicted: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """RMS error over the torque range, per joint [-]."""
    rms = np.sqrt(np.mean((predicted - measured) ** 2, axis=0))
    return rms / np.ptp(measured, axis=0)


def test_servo_torques_equal_inverse_dynamics(servo_run):
    # The sensor torque at a state against eq. 9 with that state's qacc (MuJoCo's forward
    # dynamics of the same state), every joint within 1 % RMS of its torque range.
    model, joints, log, _ = servo_run
    for leg in LEGS:
        dyn = LegDynamics.from_model(model, leg)
        cols = [joints.index(f"{leg}_{role}") for role in JOINT_ROLES]
        q, qd, qacc = log["q"][:, cols], log["qd"][:, cols], log["qacc"][:, cols]
        predicted = dyn.inverse_dynamics(q, qd, qacc) + _drive_terms(
            model, _dofs(model, leg), qd, qacc
        )
        errors = _rel_rms(predicted, log["torque"][:, cols])
        assert np.all(errors <= 0.01), dict(zip(JOINT_ROLES, errors, strict=True))
    # The servos really work against the leg's dynamics: every torque swings by > 0.3 N m
    # (the knee only swings the 0.52 kg calf; with the 5 Hz servos its range is 0.42 N m).
    assert np.all(np.ptp(log["torque"], axis=0) > 0.3)
    limit = model.actuator_forcerange[:, 1]
    assert np.all(np.max(np.abs(log["torque"]), axis=0) < limit[: len(joints)])  # unclipped


def test_applied_motion_needs_the_implicit_damping_torque(servo_run):
    # The model integrates the servo damping implicitly through a numerical armature dt kv
    # (SimOptions.consistent_damping): Euler applies qacc itself, but qacc solves
    # (M + dt Kv) qacc = sensor - c, so the torque that moved the rigid leg is
    # sensor - dt kv qacc = sensor - kv (v[k+1] - v[k]), the torque quadsim logs. Eq. 9 of the
    # rigid leg (no armature) with the applied acceleration reproduces it, not the sensor.
    model, joints, log, _ = servo_run
    assert sim.damping_scheme(model) == "consistent"
    dt = model.opt.timestep
    np.testing.assert_allclose(log["applied"], log["qacc"], rtol=1e-6, atol=1e-6)
    for leg in LEGS:
        dyn = LegDynamics.from_model(model, leg)
        dofs = _dofs(model, leg)
        cols = [joints.index(f"{leg}_{role}") for role in JOINT_ROLES]
        acts = [model.actuator(f"{leg}_{role}").id for role in JOINT_ROLES]
        kv = -(model.actuator_gear[acts, 0] ** 2) * model.actuator_biasprm[acts, 2]
        np.testing.assert_allclose(model.dof_armature[dofs], dt * kv, rtol=1e-5)  # MJCF: 6 digits
        q, qd, acc = log["q"][:, cols], log["qd"][:, cols], log["applied"][:, cols]
        sensor = log["torque"][:, cols]
        applied = sensor - dt * kv * acc
        predicted = dyn.inverse_dynamics(q, qd, acc) + model.dof_damping[dofs] * qd
        assert np.all(_rel_rms(predicted, applied) <= 0.01)
        # The gap is not small: the raw sensor misses eq. 9 of the real motion by > 5 %.
        assert np.all(_rel_rms(predicted, sensor) > 0.05)


def test_servo_run_follows_the_reference(servo_run):
    # The run itself: the servos move each joint through most of its reference swing, so the
    # torque comparisons above cover a real motion (the exact lag depends on the servo gains).
    model, joints, log, _ = servo_run
    t = np.arange(len(log["q"])) * model.opt.timestep
    for leg in LEGS:
        ref, _ = _servo_reference(t, SERVO_PHASES[leg])
        cols = [joints.index(f"{leg}_{role}") for role in JOINT_ROLES]
        assert np.all(np.ptp(log["q"][:, cols], axis=0) > 0.7 * np.ptp(ref, axis=0))
        assert np.max(np.abs(log["q"][:, cols] - ref)) < 0.5 * np.max(np.ptp(ref, axis=0))


def test_is_singular_matches_the_dynamics_geometry(models):
    # The dynamics and kinematics share one LegGeometry: the paper's touchdown is singular.
    dyn = LegDynamics.from_model(models["committed"], "FR")
    assert kin.is_singular(dyn.geometry, kin.PAPER_TOUCHDOWN)
