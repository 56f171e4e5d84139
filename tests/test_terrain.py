"""Terrains (issue #13): slopes, stairs and rough ground, built, known and crossed."""

from __future__ import annotations

import dataclasses
import json

import mujoco
import numpy as np
import pytest
from conftest import spec_for
from mcap.reader import make_reader

from quadsim import gait as G
from quadsim import locomotion, mcap_log, runner, terrain
from quadsim.control import loop
from quadsim.control.interface import Controller
from quadsim.control.model_controller import stand_pose
from quadsim.errors import ConfigError, SimulationError
from quadsim.params import LEGS

SHIPPED = ("flat", "slope_up", "slope_down", "stairs", "rough")
SPEED = 0.3
"""The issue's acceptance speed [m/s]."""


@pytest.fixture(scope="module", params=SHIPPED[1:])
def built(request):
    """A shipped terrain and the torque-driven scene built with it."""
    t = terrain.Terrain(terrain.load_terrain(request.param))
    return t, locomotion.scene(None, "model", committed=True, terrain=t)


def _ray_heights(model, xy):
    """The ground's height under each point as MuJoCo's collision geometry has it."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    ground_only = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)  # the robot is in groups 2, 3
    geom = np.array([-1], dtype=np.int32)
    out = []
    for x, y in xy:
        d = mujoco.mj_ray(model, data, np.array([x, y, 5.0]), np.array([0, 0, -1.0]),
                          ground_only, 1, -1, geom)  # fmt: skip
        out.append(5.0 - d)
    return np.array(out)


def test_shipped_terrains_are_the_issues():
    specs = {n: terrain.load_terrain(n) for n in SHIPPED}
    assert specs["flat"].kind == "flat"
    for n, sign in (("slope_up", 1), ("slope_down", -1)):
        assert specs[n].kind == "slope"
        assert specs[n].angle == pytest.approx(sign * np.radians(10), abs=1e-6)
    s = specs["stairs"]
    assert (s.kind, s.steps, s.rise, s.run) == ("stairs", 5, 0.06, 0.30) and s.landing > 0
    r = specs["rough"]
    assert (r.kind, r.amplitude) == ("heightfield", 0.02)
    field = terrain.Terrain(r)._field
    assert field.min() >= 0.0  # lifted onto the floor
    # +-2 cm about its mean: away from the faded edges the field spans 2 to 4 cm, and it
    # scales with the amplitude.
    fade = int(round(0.5 / r.cell))
    inner = field[fade:-fade, fade:-fade]
    assert 0.02 <= inner.max() - inner.min() <= 0.04
    double = terrain.Terrain(dataclasses.replace(r, amplitude=0.04))._field
    np.testing.assert_allclose(double, 2 * field, atol=1e-12)


def test_height_is_the_simulated_ground(built):
    """What the controller knows of the ground is what the feet will hit."""
    t, model = built
    rng = np.random.default_rng(0)
    xy = np.column_stack([rng.uniform(-1.0, 12.0, 400), rng.uniform(-1.5, 1.5, 400)])
    assert np.abs(_ray_heights(model, xy) - t.height(xy[:, 0], xy[:, 1])).max() < 1e-6


def test_terrain_takes_its_material_from_the_table():
    slope = terrain.load_terrain("slope_up")
    model = locomotion.scene(None, "model", True, terrain=terrain.Terrain(slope))
    g, floor = model.geom("terrain_slope"), model.geom("floor")
    # Steel by default: the floor's contact, from the same row of the table.
    assert g.friction[0] == floor.friction[0]
    assert g.solref == pytest.approx(floor.solref, rel=1e-6)  # the XML holds 8 digits
    rubber = terrain.Terrain(dataclasses.replace(slope, material="rubber"))
    with pytest.raises(ConfigError, match="material = 'rubber'.*aluminium_6061.*valid pairs"):
        locomotion.scene(None, "model", True, terrain=rubber)


def test_slope_normal():
    t = terrain.Terrain(terrain.load_terrain("slope_up"))
    n = t.normal(3.0, 0.0)
    assert np.degrees(np.arccos(n[2])) == pytest.approx(10.0, abs=0.01)
    assert n[0] < 0  # leaning back against the climb
    assert np.allclose(t.normal(0.0, 0.0), [0, 0, 1])


def test_stair_footholds_stay_off_the_edges():
    s = terrain.load_terrain("stairs")
    t = terrain.Terrain(s)
    r = 0.02
    x = np.linspace(0.0, 4.0, 4001)
    safe = t.safe_x(x, r)
    edges = s.run_in + s.run * np.arange(s.steps)
    gap = np.abs(safe[:, None] - edges[None, :]).min(axis=1)
    assert gap.min() >= r + terrain.EDGE_MARGIN - 1e-12
    assert np.abs(safe - x).max() <= r + terrain.EDGE_MARGIN + 1e-12
    # A foothold that drifts over an edge keeps the side it chose.
    side = np.zeros(1)
    before = t.safe_x([edges[2] - 0.01], r, side)
    after = t.safe_x([edges[2] + 0.01], r, side)
    assert before[0] == after[0] < edges[2]


@pytest.mark.parametrize(
    "key, value, match",
    [
        ("kind", "cliff", "kind"),
        ("angle", 1.0, "angle"),
        ("rise", 0.0, "rise"),
        ("bumps", 3, "bumps"),
        ("material", "unobtainium", "material.*structural_steel"),
        ("run_in", 0.2, r"run_in.*\[0.5, 100"),
    ],
)
def test_bad_terrain_file_names_the_field(tmp_path, key, value, match):
    path = tmp_path / "bad.toml"
    path.write_text(f'name = "bad"\n{key} = {json.dumps(value)}\n')
    with pytest.raises(ConfigError, match=match):
        terrain.load_terrain(path)


def test_a_terrain_file_is_named_after_itself_by_default(tmp_path):
    path = tmp_path / "my_steps.toml"
    path.write_text('kind = "stairs"\n')
    assert terrain.load_terrain(path).name == "my_steps"


def test_the_ground_drops_where_the_boxes_end():
    """No edge the controller and the fall check do not know about."""
    for name in ("slope_up", "slope_down", "stairs"):
        t = terrain.Terrain(terrain.load_terrain(name))
        model = locomotion.scene(None, "model", True, terrain=t)
        # Off the exact edges (where a ray may graze either side of a box's face).
        xy = np.column_stack([np.linspace(-60.0, 70.0, 2601) + 0.0123, np.zeros(2601)])
        assert np.abs(_ray_heights(model, xy) - t.height(xy[:, 0], xy[:, 1])).max() < 1e-6


def test_unknown_terrain_lists_the_shipped_ones():
    with pytest.raises(ConfigError, match="slope_up.*stairs"):
        terrain.load_terrain("moon")


def test_servo_mode_refuses_uneven_ground(tmp_path):
    gait = G.load_gait("trot").with_overrides(speed=SPEED)
    with pytest.raises(ConfigError, match="servo.*--control model"):
        runner.run(spec_for(gait, 3.0, tmp_path / "x", control="servo", progress=False,
                   terrain=terrain.Terrain(terrain.load_terrain("stairs"))))  # fmt: skip
    assert not (tmp_path / "x").exists()


class _Limp(Controller):
    """No torque at all: the robot collapses where it stands."""

    rate_hz = 500.0

    def reset(self, model, data):
        self.tau = np.zeros(12)

    def compute(self, t, data):
        return self.tau


def test_a_fall_is_measured_from_the_ground_under_the_trunk(params):
    """On the slope_down platform (1.06 m up) a collapse is a fall, though the trunk stays
    far above the floor plane's height."""
    t = terrain.Terrain(terrain.load_terrain("slope_down"))
    model = locomotion.scene(None, "model", True, terrain=t)
    gait = G.load_gait("trot")
    qpos = stand_pose(model, gait, params.leg.foot_radius, float(t.height(0.0, 0.0)))
    with pytest.raises(SimulationError, match=r"fell") as err:
        loop.run(model, _Limp(), gait, 3.0, initial_qpos=qpos, terrain=t)
    assert 0.0 < err.value.time_s < 3.0
    assert t.base > 1.0


# -- crossing them (model control, trot at 0.3 m/s) ------------------------------------------


@pytest.fixture(scope="module")
def crossings(tmp_path_factory):
    """Each uneven terrain crossed by run_trot.py's runner: {name: RunResult}."""
    gait = G.load_gait("trot").with_overrides(speed=SPEED)
    out = {}
    for name, duration in (("flat", 12.0), ("slope_up", 12.0), ("slope_down", 12.0),
                           ("stairs", 15.0), ("rough", 12.0)):  # fmt: skip
        folder = tmp_path_factory.mktemp(name)
        out[name] = runner.run(spec_for(
            gait, duration, folder, progress=False, write_rerun=name == "stairs",
            terrain=terrain.Terrain(terrain.load_terrain(name)),
        ))  # fmt: skip
    return out


@pytest.mark.parametrize("name", ["slope_up", "slope_down", "rough"])
def test_crosses_within_15_percent_of_the_speed(crossings, name):
    s = crossings[name].summary
    assert s["terrain"] == name
    assert s["mean_speed_mps"] == pytest.approx(SPEED, rel=0.15)
    assert s["duration_s"] == pytest.approx(12.0)
    assert s["min_trunk_clearance_m"] > 0.3


def test_slopes_change_the_trunk_height_by_the_slope(crossings):
    """Up and down by tan(10 deg) per metre of slope covered, and pitched with it."""
    for name, sign in (("slope_up", 1), ("slope_down", -1)):
        rec = crossings[name].record
        t = terrain.Terrain(terrain.load_terrain(name))
        x0, x1 = rec.trunk_pos[0, 0], rec.trunk_pos[-1, 0]
        ground = float(t.height(x1, 0.0) - t.height(x0, 0.0))
        assert sign * ground > 0.3
        # The height follows the lower foot of each pair where it last stood, up to a stride
        # (speed x period) behind its hip: up a slope the trunk may ride that much lower.
        stride = SPEED * G.load_gait("trot").period
        lag = stride * np.tan(np.radians(10)) + 0.01
        rise = crossings[name].summary["trunk_rise_m"]
        assert (
            ground - lag < rise < ground + 0.01 if sign > 0 else ground - 0.01 < rise < ground + lag
        )
        assert crossings[name].summary["max_abs_pitch_from_ground_deg"] < 5.0


def test_climbs_all_five_stairs_within_15_s(crossings):
    result = crossings["stairs"]
    s, rec = result.summary, result.record
    assert s["trunk_rise_m"] == pytest.approx(5 * 0.06, abs=0.005)  # five 6 cm steps up
    spec = terrain.load_terrain("stairs")
    last_riser = spec.run_in + (spec.steps - 1) * spec.run
    model = locomotion.scene(None, "model", True)
    data = mujoco.MjData(model)
    data.qpos[:3], data.qpos[3:7], data.qpos[7:] = rec.trunk_pos[-1], rec.trunk_quat[-1], rec.q[-1]
    mujoco.mj_kinematics(model, data)
    feet = np.array([data.site(f"{leg}_foot").xpos for leg in LEGS])
    assert (feet[:, 0] > last_riser).all()  # every foot on the landing
    top = spec.steps * spec.rise + 0.02  # foot centres: a radius above the landing
    assert feet[rec.stance[-1], 2] == pytest.approx(top, abs=0.005)
    assert (feet[:, 2] > top - 0.005).all()
    assert s["warnings"] == []


def test_stairs_load_the_knees_more_than_flat_ground(crossings):
    """Climbing bends the knees further under the same weight (docs/terrain.md)."""
    flat = crossings["flat"].summary["joints"]  # the same trot at the same speed
    stairs = crossings["stairs"].summary["joints"]
    knees = [f"{leg}_knee" for leg in LEGS]
    assert max(stairs[k]["rms_Nm"] for k in knees) > max(flat[k]["rms_Nm"] for k in knees)


def test_the_logs_carry_the_terrain(crossings):
    result = crossings["stairs"]
    from rerun.chunk import RrdReader

    store = RrdReader(result.paths["rrd"]).stream().collect()
    paths = {str(p) for p in store.schema().entity_paths()}
    assert {f"/world/terrain/terrain_step{k}" for k in range(5)} <= paths
    with open(result.paths["mcap"], "rb") as f:
        (record,) = [m for m in make_reader(f).iter_metadata() if m.name == "quadsim"]
    meta = record.metadata
    # A recording rebuilt from the MCAP stands on the same terrain.
    from quadsim.commands.replay import rebuild

    rebuilt = result.paths["mcap"].parent / "rebuilt.rrd"
    rebuild(result.paths["mcap"], rebuilt)
    store = RrdReader(rebuilt).stream().collect()
    assert {f"/world/terrain/terrain_step{k}" for k in range(5)} <= {
        str(p) for p in store.schema().entity_paths()
    }
    assert meta["terrain"] == "stairs" and meta["terrain.rise"] == "0.06"


def test_cli_rejects_a_bad_terrain_before_running(load_script, tmp_path, capsys):
    run_trot = load_script("run_trot")
    out = tmp_path / "run"
    assert run_trot.main(["--terrain", "moon", "--out", str(out), "--quiet"]) == 2
    assert "shipped terrains: flat, rough, slope_down, slope_up, stairs" in capsys.readouterr().err
    argv = ["--terrain", "stairs", "--control", "servo", "--out", str(out), "--quiet"]
    assert run_trot.main(argv) == 2
    assert not out.exists()
    study = load_script("terrain_study")
    assert study.main(["--speed", "2", "--out", str(tmp_path / "s")]) == 2
    assert "--speed 2: valid range [0.1, 0.6] m/s" in capsys.readouterr().err


def test_the_default_flat_terrain_runs_in_servo_mode(load_script, tmp_path):
    """run_trot.py passes the flat terrain to every run: a servo run must not need it."""
    run_trot = load_script("run_trot")
    out = tmp_path / "servo"
    argv = ["--control", "servo", "--duration", "3", "--out", str(out), "--quiet", "--no-rerun"]
    assert run_trot.main(argv) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["terrain"] == "flat" and s["control_mode"] == "servo"
    # On the floor the clearance is the trunk's least height over the whole run.
    lowest = mcap_log.read_mcap(out / "trot.mcap")["trunk_position"][:, 2].min()
    assert s["min_trunk_clearance_m"] == pytest.approx(lowest, abs=1e-12)


@pytest.mark.parametrize("name", SHIPPED)
def test_the_compiled_ground_is_the_terrains_to_the_bit(name):
    """kernels.ground_height, ground_normal and safe_x (the compiled control loop's ground)
    against Terrain.height, normals and safe_x."""
    from quadsim.control import kernels

    t = terrain.Terrain(terrain.load_terrain(name))
    tp, field = t.kernel_params()
    rng = np.random.default_rng(7)
    x, y = rng.uniform(-1.0, 12.0, 3000), rng.uniform(-2.5, 2.5, 3000)
    x[:5] = [np.nan, -60.0, 0.0, t.spec.run_in, 1e3]  # off the features and a diverged state
    heights = np.array([kernels.ground_height(tp, field, a, b) for a, b in zip(x, y, strict=True)])
    np.testing.assert_array_equal(heights, t.height(x, y))
    normals = np.empty((x.size, 3))
    for i in range(x.size):
        kernels.ground_normal(tp, field, x[i], y[i], normals[i])
    np.testing.assert_array_equal(normals[5:], t.normals(x[5:], y[5:]))
    side = np.zeros(x.size)
    side[::3] = rng.choice([-1.0, 1.0], side[::3].size)
    expected_side = side.copy()
    expected = t.safe_x(x[5:], 0.02, expected_side[5:])
    moved = np.array([kernels.safe_x(tp, x[i], 0.02, side, i) for i in range(5, x.size)])
    np.testing.assert_array_equal(moved, expected)
    np.testing.assert_array_equal(side[5:], expected_side[5:])
    if name == "stairs":
        assert np.any(moved != x[5:])  # some points sat near an edge
