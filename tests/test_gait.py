from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quadsim import gait as G
from quadsim import kinematics as K
from quadsim.control.config import ControlConfig
from quadsim.errors import ConfigError, ReachError
from quadsim.params import LEGS
from quadsim.sim import leg_geometries

GAIT_NAMES = sorted(p.stem for p in G.GAITS_DIR.glob("*.toml"))


@pytest.fixture(scope="module")
def geoms(scene):
    return leg_geometries(scene)


def test_shipped_gaits_present():
    assert {"trot", "walk", "pace", "bound", "trot_paper"} <= set(GAIT_NAMES)


@pytest.mark.parametrize("name", GAIT_NAMES)
def test_gait_files_load_and_stay_in_reach(name, geoms):
    g = G.load_gait(name)
    G.check_reach(g, geoms)


def test_trot_pairs_diagonals():
    off = G.load_gait("trot").phase_offsets
    assert off.FR == off.RL and off.FL == off.RR
    assert abs(off.FR - off.FL) == 0.5


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("duty_factor = 1.2", "duty_factor = 1.2 is out of range; valid range (0, 1)"),
        ("period = -0.5", "period"),
        ("step_heigth = 0.05", "unknown key 'step_heigth'"),
        ("swing_profile = 'zigzag'", "'polynomial', 'cycloid'"),
        ("period = 'fast'", "period must be a number"),
        ("[phase_offsets]\nFL = 1.5", "phase_offsets.FL"),
        ("[phase_offsets]\nXX = 0.1", "unknown key 'XX' in [phase_offsets]"),
    ],
)
def test_bad_gait_files_name_the_field(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n")
    with pytest.raises(ConfigError) as info:
        G.load_gait(path)
    assert needle in str(info.value)
    assert "bad.toml" in str(info.value)


def test_unknown_gait_name_lists_shipped():
    with pytest.raises(ConfigError, match="shipped gaits: .*trot"):
        G.load_gait("moonwalk")


def test_unreachable_gait_reports_mm(geoms):
    g = dataclasses.replace(G.load_gait("trot"), stance_height=0.45)
    with pytest.raises(ReachError, match=r"out of reach by \d+\.\d+ mm"):
        G.check_reach(g, geoms)


@pytest.mark.parametrize("name", ["trot", "trot_paper", "walk"])
def test_feet_meet_and_leave_ground_at_ground_speed(name, geoms):
    g = G.load_gait(name)
    geom = geoms["FL"]
    eps = 1e-9
    phases = np.array([g.duty_factor - eps, g.duty_factor + eps, 1 - eps, eps])
    pos, vel = G.foot_trajectory(g, geom, phases)
    # Hip-frame foot velocity equals minus the trunk speed on both sides of lift-off and
    # touchdown: zero velocity relative to the ground, horizontally and vertically at lift-off.
    np.testing.assert_allclose(vel[:, 0], -g.speed, atol=1e-6)
    np.testing.assert_allclose(vel[:2, 2], 0.0, atol=1e-6)
    if g.touchdown_x is not None:  # touchdown inside the workspace: at rest on the ground
        np.testing.assert_allclose(vel[2, 2], 0.0, atol=1e-6)
    else:  # straight leg: it descends perpendicular to the leg (docs/gait.md)
        x_td = G.touchdown_x(g, geom)
        assert vel[2, 2] == pytest.approx(-g.speed * x_td / g.stance_height, rel=1e-3)
    np.testing.assert_allclose(pos[0], pos[1], atol=1e-7)
    np.testing.assert_allclose(pos[2], pos[3], atol=1e-7)


def test_velocity_is_derivative_of_position(geoms):
    g = G.load_gait("trot")
    phase = np.linspace(0, 1, 4001, endpoint=False)
    pos, vel = G.foot_trajectory(g, geoms["RR"], phase)
    dt = g.period / 4000
    fd = np.gradient(pos, dt, axis=0)
    np.testing.assert_allclose(fd[2:-2], vel[2:-2], atol=2e-3 * max(g.speed, 0.1))


def test_stance_is_straight_and_swing_lifts(geoms):
    g = G.load_gait("trot")
    phase = np.linspace(0, 1, 1000, endpoint=False)
    pos, _ = G.foot_trajectory(g, geoms["FR"], phase)
    stance = phase < g.duty_factor
    np.testing.assert_allclose(pos[stance, 2], -g.stance_height)
    assert np.all(np.diff(pos[stance, 0]) < 0)
    assert pos[~stance, 2].max() == pytest.approx(-g.stance_height + g.step_height, abs=2e-3)


def test_paper_gait_ends_swing_in_the_singular_state(geoms):
    """The paper's end of swing: theta1 = 0, theta2 = 12.32 deg forward, theta3 = 0, |J| = 0."""
    g = G.load_gait("trot_paper")
    for leg in LEGS:
        pos, _ = G.foot_trajectory(g, geoms[leg], np.array([1 - 1e-12]))
        q = K.inverse_kinematics(geoms[leg], pos)[0]
        np.testing.assert_allclose(q, K.PAPER_TOUCHDOWN, atol=2e-4)
        assert K.is_singular(geoms[leg], q)


def test_default_trot_touches_down_away_from_singularity(geoms):
    g = G.load_gait("trot")
    pos, _ = G.foot_trajectory(g, geoms["FL"], np.array([0.0]))
    q = K.inverse_kinematics(geoms["FL"], pos)[0]
    assert q[2] < -0.2  # knee bent by more than 11 deg at touchdown
    assert not K.is_singular(geoms["FL"], q)


def test_setpoints_diagonal_legs_identical(geoms):
    g = G.load_gait("trot")
    t = np.arange(0, 3.0, 0.0005)
    sp = G.setpoints(g, geoms, t)
    q = sp.q.reshape(len(t), 4, 3)
    # FR and RL (and FL and RR) share phase and leg geometry up to mirroring.
    np.testing.assert_allclose(q[:, 1], q[:, 2], atol=1e-12)
    np.testing.assert_allclose(q[:, 0], q[:, 3], atol=1e-12)
    assert np.all(sp.q[t < g.settle_time] == 0.0)
    # Continuous at the end of the ramp (no jump for the servos).
    k = np.searchsorted(t, g.start_time)
    assert np.abs(sp.q[k] - sp.q[k - 1]).max() < 1e-3


def test_step_length_ramps_up(geoms):
    g = G.load_gait("trot")
    assert G.step_scale(g, np.array([0, 1, 3, 10])).tolist() == [0.0, 1 / 3, 1.0, 1.0]


def test_overrides():
    g = G.load_gait("trot")
    fast = g.with_overrides(speed=0.5)
    assert fast.speed == pytest.approx(0.5)
    assert g.with_overrides(period=0.6).period == 0.6
    with pytest.raises(ConfigError, match="period"):
        g.with_overrides(period=-1.0)
    with pytest.raises(ConfigError, match="speed"):
        g.with_overrides(speed=float("nan"))


def test_dataclass_defaults_are_the_paper_gait_file():
    # The paper's gait is driven by motion drivers (servos); a gait file without a [control]
    # table gets the model controller.
    paper = G.Gait(control=ControlConfig(mode="servo"))
    assert paper == G.load_gait("trot_paper")
    assert G.Gait().control.mode == "model"
