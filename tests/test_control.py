"""The closed-loop controller: its parts, the loop, and what it must achieve (issue #8)."""

from __future__ import annotations

import dataclasses
import re

import mujoco
import numpy as np
import pytest

from quadsim import analysis, locomotion
from quadsim import gait as G
from quadsim import model as qmodel
from quadsim.control import loop, swing
from quadsim.control.balance import ForceQP
from quadsim.control.command import SpeedCommand
from quadsim.control.config import ControlGains
from quadsim.control.interface import Controller
from quadsim.control.model_controller import ModelController, stand_pose
from quadsim.errors import ConfigError, SimulationError
from quadsim.kinematics import LegGeometry, inverse_kinematics
from quadsim.params import GRAVITY, JOINTS, LEGS

HIPS_KNEES = [j for j in JOINTS if not j.endswith("abduction")]


@pytest.fixture(scope="module")
def runs(torque_scene, params):
    """Closed-loop records by (gait, speed, gain scale, duration), simulated once each."""
    cache = {}

    def get(name="trot", speed=None, gain_scale=1.0, duration=12.0, **kw):
        key = (name, speed, gain_scale, duration, repr(sorted(kw.items())))
        if key not in cache:
            g = G.load_gait(name)
            if speed is not None:
                g = g.with_overrides(speed=speed)
            cache[key] = locomotion.run_gait(
                torque_scene, g, duration, params, gain_scale=gain_scale, **kw
            )
        return cache[key]

    return get


# -- the parts ----------------------------------------------------------------------------


def test_torque_driven_scene_has_motors_limited_by_the_drive(torque_scene, scene, params):
    act = [torque_scene.actuator(j).id for j in JOINTS]
    assert np.all(torque_scene.actuator_gainprm[act, 0] == 1.0)
    assert np.all(torque_scene.actuator_biasprm[act, :3] == 0.0)
    limits = np.repeat(np.array([params.servo.torque_limit]), 4, axis=0).ravel()
    np.testing.assert_allclose(torque_scene.actuator_ctrlrange[act, 1], limits)
    np.testing.assert_allclose(torque_scene.actuator_forcerange[act, 1], limits)
    # No servo, no numerical damping armature: only the (zero) rotor inertia remains.
    np.testing.assert_allclose(torque_scene.dof_armature[6:], 0.0)
    assert scene.dof_armature[6:].min() > 0  # the servo scene has it


class _Constant(Controller):
    """Asks every joint for the same torque (beyond the drive's limit)."""

    def __init__(self, value: float) -> None:
        super().__init__()
        self.value = value

    def compute(self, t, data):
        self.tau[:] = self.value
        return self.tau


def test_logged_torque_is_the_clamped_torque_applied(torque_scene, params):
    rec = loop.run(torque_scene, _Constant(1000.0), G.load_gait("trot"), 0.05, check_fall=False)
    limit = np.repeat(np.array([params.servo.torque_limit]), 4, axis=0).ravel()
    np.testing.assert_array_equal(rec.torque, np.broadcast_to(limit, rec.torque.shape))


def test_loop_refuses_a_servo_scene(scene):
    with pytest.raises(ConfigError, match="torque-driven"):
        loop.run(scene, _Constant(0.0), G.load_gait("trot"), 0.1)


def test_control_rate_is_checked_against_the_timestep(torque_scene):
    assert loop.steps_per_tick(torque_scene, 500.0) == 4
    assert loop.steps_per_tick(torque_scene, 2000.0) == 1
    with pytest.raises(ConfigError, match="rate_hz"):
        loop.steps_per_tick(torque_scene, 5000.0)
    slow = torque_scene.__copy__()
    slow.opt.timestep = 0.005
    with pytest.raises(ConfigError, match=r"sim.timestep = 0.005"):
        loop.steps_per_tick(slow, 500.0)


def _stance_feet(z: float = -0.43) -> np.ndarray:
    return np.array([[0.25, 0.17, z], [0.25, -0.17, z], [-0.25, 0.17, z], [-0.25, -0.17, z]])


def test_qp_reproduces_a_feasible_wrench():
    qp = ForceQP(mu=0.6, force_min=5.0, force_max=600.0)
    r = _stance_feet().ravel()
    wrench = np.array([10.0, -5.0, 250.0, 1.0, -2.0, 0.5])
    f = qp.solve(r, wrench, np.ones(4), np.ones(4, dtype=bool)).copy()
    # The regularisation (alpha + beta ~ 1e-3 of the wrench rows' weight) shrinks the forces
    # by about that fraction: 0.07 N of 250 N.
    np.testing.assert_allclose(qp.a @ f, wrench, rtol=1e-3, atol=0.01)


def test_qp_respects_cone_bounds_and_swing_legs():
    mu = 0.6
    qp = ForceQP(mu=mu, force_min=5.0, force_max=100.0)
    r = _stance_feet().ravel()
    stance = np.array([True, False, False, True])
    scale = np.array([1.0, 1.0, 1.0, 0.5])
    # Far more sideways force than friction allows, more weight than the bounds allow.
    wrench = np.array([0.0, 400.0, 400.0, 0.0, 0.0, 0.0])
    f = qp.solve(r, wrench, scale, stance).reshape(4, 3)
    np.testing.assert_allclose(f[~stance], 0.0, atol=1e-9)
    tangential = np.abs(f[stance, :2])
    assert np.all(tangential <= mu / np.sqrt(2) * f[stance, 2:3] + 1e-6)
    assert f[0, 2] <= 100.0 + 1e-6 and f[3, 2] <= 50.0 + 1e-6  # the ramp scales the bound
    assert f[0, 2] >= 5.0 - 1e-6


def test_speed_command_is_piecewise_linear_with_its_slope():
    cmd = SpeedCommand((1.0, 3.0, 5.0), (0.0, 0.4, 0.4))
    assert cmd.at(0.5) == (0.0, 0.0)
    v, a = cmd.at(2.0)
    assert v == pytest.approx(0.2) and a == pytest.approx(0.2)
    assert cmd.at(4.0) == (pytest.approx(0.4), 0.0)
    assert cmd.at(9.0) == (0.4, 0.0)
    with pytest.raises(ConfigError, match="increase"):
        SpeedCommand((2.0, 1.0), (0.0, 1.0))


def test_swing_path_lands_softly_where_planned():
    p0 = np.array([0.0, 0.1, 0.02])
    p1 = np.array([0.12, 0.08, 0.02])
    u = np.linspace(0, 1, 201)
    pos, vel = swing.swing_path(p0[None], p1[None], np.array([0.08]), 0.25, 0.1, u)
    np.testing.assert_allclose(pos[0], p0, atol=1e-12)
    np.testing.assert_allclose(pos[-1], p1, atol=1e-12)
    np.testing.assert_allclose(vel[[0, -1], :2], 0.0, atol=1e-12)  # at rest on the ground
    assert vel[0, 2] == pytest.approx(0.0, abs=1e-12)
    assert vel[-1, 2] == pytest.approx(-0.1)  # the touchdown speed
    assert pos[:, 2].max() == pytest.approx(0.08, abs=1e-9)


def test_unreachable_targets_are_pulled_into_the_workspace(torque_scene):
    g = LegGeometry.from_model(torque_scene, "FL")
    far = np.array([[0.5, g.offset, -0.3], [0.0, g.offset, -0.39]])
    inside = swing.reachable(g, far)
    q = inverse_kinematics(g, inside)  # would raise ReachError for the first target
    assert np.all(np.isfinite(q))
    np.testing.assert_allclose(inside[1], far[1])  # a reachable target is kept


def test_gain_scale_multiplies_every_gain():
    base = ControlGains()
    k = base.scaled(1.3)
    for f in dataclasses.fields(base):
        np.testing.assert_allclose(
            np.array(getattr(k, f.name)), 1.3 * np.array(getattr(base, f.name))
        )


def test_servo_gain_scale_keeps_the_damping_scheme(scene):
    model = locomotion.scale_servo_gains(scene.__copy__(), 0.7)
    act = [model.actuator(j).id for j in JOINTS]
    np.testing.assert_allclose(model.actuator_gainprm[act, 0], 0.7 * scene.actuator_gainprm[act, 0])
    np.testing.assert_allclose(model.actuator_biasprm[act, 2], 0.7 * scene.actuator_biasprm[act, 2])
    from quadsim import sim

    assert sim.damping_scheme(model) == "consistent"
    with pytest.raises(ConfigError, match="gain scale"):
        locomotion.scale_servo_gains(scene.__copy__(), 5.0)


# -- a controller of one's own (the ADAMS/Controls role) -------------------------------------


class StandStill(Controller):
    """Joint PD holding the pose the run starts in (gains low enough for a 2 ms hold)."""

    rate_hz = 500.0

    def reset(self, model, data):
        self.q0 = data.qpos[7:19].copy()

    def compute(self, t, data):
        self.tau[:] = 150.0 * (self.q0 - data.qpos[7:19]) - 3.0 * data.qvel[6:18]
        return self.tau


def test_a_users_controller_drives_the_robot(torque_scene, params):
    g = G.load_gait("trot")
    rec = loop.run(
        torque_scene, StandStill(), g, 2.0, initial_qpos=stand_pose(torque_scene, g, 0.02)
    )
    # It stands: the trunk holds its height and the feet carry the weight.
    assert np.ptp(rec.trunk_pos[1000:, 2]) < 0.005
    assert rec.foot_force[-1].sum() == pytest.approx(params.mass.total * GRAVITY, rel=0.02)
    np.testing.assert_array_equal(rec.q_ref, rec.q)  # no references: the measured angles


def test_same_inputs_same_numbers(runs, torque_scene, params):
    a = runs("trot", duration=3.0)
    b = locomotion.run_gait(torque_scene, G.load_gait("trot"), 3.0, params)
    for name in ("torque", "q", "foot_force", "trunk_pos"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


# -- what it achieves (issue #8, items 4-7) -----------------------------------------------------


def _walks(rec, pitch_limit=5.0, warnings=True):
    s = analysis.summary(rec, 25.4)
    assert s["control_mode"] == "model"
    assert s["mean_speed_mps"] == pytest.approx(s["commanded_speed_mps"], rel=0.10), s
    assert s["max_abs_roll_deg"] <= 5.0, s["max_abs_roll_deg"]
    assert s["max_abs_pitch_deg"] <= pitch_limit, s["max_abs_pitch_deg"]
    if warnings:
        assert s["warnings"] == []


@pytest.mark.parametrize("name", ["trot", "walk", "pace"])
def test_every_shipped_gait_walks(runs, name):
    _walks(runs(name))


def test_the_bound_walks_but_its_rear_knees_outrun_the_drives(runs):
    """docs/control.md: the bound's rear knees swing past the 30 rad/s speed limit of
    models/quadruped.toml (servo.max_speed): the one warning of its run."""
    rec = runs("bound")
    _walks(rec, pitch_limit=8.0, warnings=False)
    (warning,) = analysis.summary(rec, 25.4)["warnings"]
    assert warning.startswith("joint speeds beyond the drives' speed limits")
    fast = re.findall(r"(\w+_\w+) [\d.]+ > 30", warning)
    assert fast and all(j.startswith("R") and j.endswith("knee") for j in fast)


@pytest.mark.parametrize("speed", [0.2, 0.8, 1.0])
def test_trot_reaches_its_commanded_speed(runs, speed):
    # docs/control.md: no warning at 0.2 and 0.8 m/s. At 1 m/s a rear leg lifts off nearly
    # straight and its swing lags (a joint tracking warning): speed and attitude hold.
    _walks(runs("trot", speed=speed), warnings=speed != 1.0)


def _attitude_rms(rec) -> float:
    w = analysis.gait_window(rec)
    roll, pitch = analysis.roll_pitch(rec)
    return float(np.sqrt(np.mean(roll[w] ** 2 + pitch[w] ** 2)))


@pytest.mark.parametrize("k", [0.7, 1.3])
def test_envelope_does_not_depend_on_the_gains(runs, k):
    ref = analysis.envelope(runs("trot"))
    got = analysis.envelope(runs("trot", gain_scale=k))
    for j in HIPS_KNEES:
        assert got[j]["p95_Nm"] == pytest.approx(ref[j]["p95_Nm"], rel=0.05), j
        assert got[j]["peak_Nm"] == pytest.approx(ref[j]["peak_Nm"], rel=0.15), j
    # The gains did change the loop: the trunk's attitude error follows them (stiffer, less),
    # so an envelope that holds is not a gain scale silently dropped.
    change = _attitude_rms(runs("trot", gain_scale=k)) / _attitude_rms(runs("trot")) - 1.0
    assert change < -0.1 if k > 1 else change > 0.1, change


def test_servo_envelope_depends_on_the_gains(scene, params):
    """The contrast that motivates the controller: the same study moves the servo peaks."""
    g = G.load_gait("trot")
    env = {
        k: analysis.envelope(locomotion.run_gait(scene, g, 8.0, params, mode="servo", gain_scale=k))
        for k in (0.7, 1.0)
    }
    worst = max(abs(env[0.7][j]["peak_Nm"] / env[1.0][j]["peak_Nm"] - 1) for j in HIPS_KNEES)
    assert worst > 0.15


def test_default_trot_meets_the_papers_bounds_with_soft_touchdowns(runs):
    env = analysis.envelope(runs("trot"))
    assert max(env[j]["peak_Nm"] for j in JOINTS if j.endswith("hip")) <= 25.0
    assert max(env[j]["peak_Nm"] for j in JOINTS if j.endswith("knee")) <= 50.0


def test_lateral_push_is_recovered(runs):
    push_t = 6.0
    rec = runs("trot", duration=9.0, push=(push_t, np.array([0.0, 15.0, 0.0])))
    t = rec.time
    assert np.abs(rec.trunk_linvel[(t > push_t) & (t < push_t + 0.2), 1]).max() > 0.4  # pushed
    roll, _ = analysis.roll_pitch(rec)
    after = (t >= push_t + 1.0) & (t < push_t + 3.0)
    assert np.degrees(np.abs(roll[after]).max()) < 5.0
    x = rec.trunk_pos[after, 0]
    speed = (x[-1] - x[0]) / (t[after][-1] - t[after][0])
    assert speed == pytest.approx(rec.gait.speed, rel=0.10)


def test_ten_kilograms_more_still_walks(params):
    heavy = params.replace(
        mass=dataclasses.replace(
            params.mass, payload=params.mass.payload + 10.0, total=params.mass.total + 10.0
        )
    )
    model = qmodel.compile_scene(heavy, actuation="torque")
    rec = locomotion.run_gait(model, G.load_gait("trot"), 10.0, heavy)
    s = analysis.summary(rec, heavy.mass.total)
    assert s["mean_speed_mps"] == pytest.approx(0.4, rel=0.10)
    assert s["max_abs_roll_deg"] <= 5.0 and s["max_abs_pitch_deg"] <= 5.0
    assert s["weight_balance"] == pytest.approx(1.0, abs=0.02)


def test_stance_feet_leave_the_ground_after_lift_off(runs):
    """Planned and measured contact agree: a swinging foot carries no load for long."""
    rec = runs("trot")
    w = analysis.gait_window(rec)
    swing_load = rec.foot_force[w][~rec.stance[w]]
    assert np.mean(swing_load > 1.0) < 0.05


def test_controller_reads_its_robot(torque_scene):
    g = G.load_gait("trot")
    data = mujoco.MjData(torque_scene)
    data.qpos[:] = stand_pose(torque_scene, g, 0.02)
    mujoco.mj_forward(torque_scene, data)
    c = ModelController(g)
    c.reset(torque_scene, data)
    assert c.mass == pytest.approx(25.4, rel=1e-6)
    feet = np.array([data.site(f"{leg}_foot").xpos for leg in LEGS])
    np.testing.assert_allclose(feet[:, 2], 0.02, atol=1e-9)  # standing on the ground
    assert np.all(np.linalg.eigvalsh(c.inertia) > 0)


@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_qp_failures_are_counted_in_the_summary_and_warned(
    monkeypatch, torque_scene, params, loop: str
) -> None:
    """Issue #22 item 9: a failed stance-force QP reuses the last forces, and says so.

    Every 200th solve reports failure: through DAQP's C entry point in the compiled loop
    (quadsim.control.compiled), through its Python wrapper in the Python loop.
    """
    import ctypes

    from quadsim.control import balance, compiled, kernels

    calls = {"n": 0}
    if loop == "compiled":
        real_c = compiled.DAQP_QUADPROG

        @ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)
        def flaky_c(result, problem, settings):
            real_c(result, problem, settings)
            calls["n"] += 1
            if calls["n"] % 200 == 0:
                ctypes.c_int.from_address(result + 4 * kernels.QP_EXITFLAG).value = -1

        monkeypatch.setattr(compiled, "DAQP_QUADPROG", flaky_c)
    else:
        real = balance.daqp.solve

        def flaky(*args):
            calls["n"] += 1
            x, fval, flag, info = real(*args)
            return (x, fval, -1, info) if calls["n"] % 200 == 0 else (x, fval, flag, info)

        monkeypatch.setattr(balance.daqp, "solve", flaky)
        monkeypatch.setattr(compiled, "supports", lambda controller: False)
    rec = locomotion.run_gait(torque_scene, G.load_gait("trot"), 3.0, params)
    s = analysis.summary(rec, params.mass.total)
    assert calls["n"] == 250 + 1500  # every tick of the settling and the run solved once
    assert s["qp_failures"] == calls["n"] // 200 > 0
    first = rec.meta["first_qp_failure_s"]
    # The 200th tick at 500 Hz, counted from the settling's start (t = -settle_s).
    assert first == pytest.approx(199 / 500 - rec.meta["settle_s"], abs=1e-9)
    assert any("stance-force QP failed on" in w for w in s["warnings"])


def test_too_many_qp_failures_end_the_compiled_run_with_the_solvers_message(
    monkeypatch, torque_scene, params
) -> None:
    """More than balance.MAX_FAILURES failed solves stop the run where they happened."""
    import ctypes

    from quadsim.control import balance, compiled, kernels

    real_c = compiled.DAQP_QUADPROG
    calls = {"n": 0}

    @ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)
    def failing(result, problem, settings):
        real_c(result, problem, settings)
        calls["n"] += 1
        if calls["n"] > 400:  # from t = 0.3 s on
            ctypes.c_int.from_address(result + 4 * kernels.QP_EXITFLAG).value = -3

    monkeypatch.setattr(compiled, "DAQP_QUADPROG", failing)
    with pytest.raises(SimulationError, match=r"failed 51 times \(DAQP exit flag -3\)") as err:
        locomotion.run_gait(torque_scene, G.load_gait("trot"), 3.0, params)
    # The 451st solve is the run's tick 200 (t = 0.4 s) after the 250 of the settling.
    assert err.value.time_s == pytest.approx((450 - 250) / 500, abs=1e-9)
    assert balance.MAX_FAILURES == 50


@pytest.mark.parametrize("robot", ["paper", "go1", "anymal_c"])
def test_the_compiled_foot_jacobians_are_mujocos_to_the_bit(robot: str) -> None:
    """kernels.site_jacobians (in the tick) against mj_jacSite at a moving, tilted state."""
    from quadsim.run import RunSpec, prepare

    if robot == "go1":
        from tests.robots import gym_model

        gym_model("go1")
    elif robot == "anymal_c":
        from tests.robots import erd_model

        erd_model("anymal_c_simple_description/urdf/anymal.urdf")
    prep = prepare(RunSpec(robot=None if robot == "paper" else robot, duration=1.0))
    model = prep.model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    rng = np.random.default_rng(3)
    data.qpos[3:7] = [0.96, 0.1, -0.2, 0.15]
    data.qpos[7:] += rng.normal(scale=0.2, size=model.nq - 7)
    data.qvel[:] = rng.normal(size=model.nv)
    mujoco.mj_forward(model, data)
    ctrl = ModelController(prep.gait)
    ctrl.reset(model, data)
    from quadsim.control import kernels

    jac = np.full((12, model.nv), np.nan)
    kernels.site_jacobians(
        data.cdof, data.subtree_com, data.site_xpos, ctrl._site_ids, ctrl._jac_roots,
        ctrl._jac_chains, ctrl._jac_len, jac,
    )  # fmt: skip
    want = np.zeros((12, model.nv))
    for i, site in enumerate(ctrl.sites):
        mujoco.mj_jacSite(model, data, want[3 * i : 3 * i + 3], None, site)
    assert np.array_equal(jac, want)
    assert np.count_nonzero(want) > 12 * 6  # the base and each leg's own joints
