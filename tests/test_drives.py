from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import spec_for

from quadsim import drives as D
from quadsim import gait as G
from quadsim import runner
from quadsim.errors import ConfigError
from quadsim.params import JOINTS


@pytest.fixture(scope="module")
def size_drives(load_script):
    return load_script("size_drives")


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    runner.run(spec_for(G.load_gait("trot"), 3.5, out, progress=False))  # one steady cycle
    return out


# A small catalogue written for the tests: two integrated actuators, one bare motor, two
# reducers. Figures are invented and chosen so the arithmetic is easy to follow.
SYNTHETIC = """
[motors.light]
name = "Light QDD"
kind = "integrated"
mass_kg = 0.5
continuous_torque_nm = 10.0
peak_torque_nm = 30.0
max_speed_radps = 30.0
ratio = 9.0
source = "test fixture"

[motors.heavy]
name = "Heavy QDD"
kind = "integrated"
mass_kg = 1.5
continuous_torque_nm = 40.0
peak_torque_nm = 100.0
max_speed_radps = 20.0
ratio = 9.0
source = "test fixture"

[motors.bare]
name = "Bare motor"
kind = "bare"
mass_kg = 0.3
continuous_torque_nm = 1.0
peak_torque_nm = 4.0
max_speed_radps = 400.0
allowed_ratios = [10.0]
source = "test fixture"

[reducers.r10]
name = "Planetary i=10"
ratio = 10.0
efficiency = 0.9
rated_torque_nm = 20.0
peak_torque_nm = 30.0
max_input_speed_radps = 300.0
mass_kg = 0.4
source = "test fixture"

[reducers.r20]
name = "Planetary i=20 (not allowed with the bare motor)"
ratio = 20.0
efficiency = 0.9
rated_torque_nm = 50.0
peak_torque_nm = 80.0
max_input_speed_radps = 300.0
mass_kg = 0.1
source = "test fixture"
"""


@pytest.fixture()
def synthetic(tmp_path) -> D.Catalogue:
    path = tmp_path / "drives.toml"
    path.write_text(SYNTHETIC)
    return D.load_catalogue(path)


def _req(peak=10.0, rms=4.0, speed=5.0, power=20.0, points=()) -> D.Requirement:
    return D.Requirement("FL_hip", peak, rms, speed, power, operating_points=tuple(points))


# --------------------------------------------------------------------------- catalogue


def test_catalogue_loads_and_every_entry_has_a_source():
    cat = D.load_catalogue()
    assert 8 <= len(cat.motors) <= 15
    assert len(cat.reducers) >= 3
    for entry in [*cat.motors.values(), *cat.reducers.values()]:
        assert len(entry.source.strip()) > 20, entry.name
    peaks = [d.peak_torque_nm for d in cat.drives()]
    assert min(peaks) <= 10.0 and max(peaks) >= 100.0  # spans the ~5 to ~150 N m range
    kinds = {m.kind for m in cat.motors.values()}
    assert kinds == {"integrated", "bare"}


def test_catalogue_inertias_are_reflected_with_ratio_squared():
    cat = D.load_catalogue()
    drives = {d.id: d for d in cat.drives()}
    # AK80-64: 564.5 g cm^2 at the rotor, 64:1 -> 0.231 kg m^2 at the joint.
    assert cat.motors["cubemars_ak80_64"].rotor_inertia == pytest.approx(564.5e-7)
    assert drives["cubemars_ak80_64"].reflected_inertia_kgm2 == pytest.approx(0.2312, abs=1e-4)
    # AK10-9: 1002 g cm^2 x 9^2 = 0.0081 kg m^2, some 28 times less.
    assert drives["cubemars_ak10_9_v2"].reflected_inertia_kgm2 == pytest.approx(0.0081, abs=1e-4)
    # Bare motor + reducer: (J_rotor + J1) x N^2, TBM-6051 4.75e-5 + TP010 J1 1.94 kg cm^2.
    combo = drives["kollmorgen_tbm_6051_a+beckhoff_tp010_mf_r10"]
    assert combo.reflected_inertia_kgm2 == pytest.approx((4.75e-5 + 1.94e-4) * 100)
    # The DAMIAO listing prints no inertia: kept, evaluated, flagged, nothing invented.
    assert cat.motors["damiao_dm_j8009_2ec"].rotor_inertia is None
    assert not drives["damiao_dm_j8009_2ec"].inertia_known
    assert [d.id for d in cat.drives() if not d.inertia_known] == ["damiao_dm_j8009_2ec"]


def test_catalogue_speeds_are_converted_to_radps():
    cat = D.load_catalogue()
    # AK80-64: 75 rpm no-load at 48 V on the product page.
    assert cat.motors["cubemars_ak80_64"].max_speed_radps == pytest.approx(75 * D.RPM, rel=1e-3)
    # TP004 MF: n1Max 7500 1/min.
    tp = cat.reducers["beckhoff_tp004_mf_r10"]
    assert tp.max_input_speed_radps == pytest.approx(7500 * D.RPM, rel=1e-3)


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("peak_torque_nm = 30.0", "peak_torque_nm = -1.0", "motors.light.peak_torque_nm"),
        ("mass_kg = 0.5", "mass_kg = 0.0", "motors.light.mass_kg"),
        ('kind = "integrated"', 'kind = "hydraulic"', "motors.light.kind"),
        ("efficiency = 0.9", "efficiency = 1.2", "reducers.r10.efficiency"),
        ("allowed_ratios = [10.0]", "allowed_ratios = [0.5]", "motors.bare.allowed_ratios[0]"),
        ('source = "test fixture"', 'source = " "', "motors.light.source"),
        ("ratio = 9.0", "ratio = 9.0\nrpm = 3000", "unknown key 'rpm' in [motors.light]"),
        ("peak_torque_nm = 30.0", "peak_torque_nm = 5.0", "motors.light.peak_torque_nm = 5.0"),
        (
            "peak_torque_nm = 30.0",
            "peak_torque_nm = 30.0\nrotor_inertia = -1e-5",
            "motors.light.rotor_inertia = -1e-05 is out of range",
        ),
        ("mass_kg = 0.4", "mass_kg = 0.4\ninput_inertia = 2.0", "reducers.r10.input_inertia"),
        ("ratio = 9.0\n", "rotor_inertia = 1e-4\n", "motors.light.ratio is missing"),
    ],
)
def test_validation_error_names_the_entry_and_field(tmp_path, old, new, expected):
    path = _write(tmp_path, SYNTHETIC.replace(old, new, 1))
    with pytest.raises(ConfigError) as exc:
        D.load_catalogue(path)
    msg = str(exc.value)
    assert expected in msg
    assert str(path) in msg
    if "range" in msg:
        assert "valid range" in msg


def test_missing_field_is_named(tmp_path):
    path = _write(tmp_path, SYNTHETIC.replace("max_speed_radps = 30.0\n", "", 1))
    with pytest.raises(ConfigError, match="max_speed_radps"):
        D.load_catalogue(path)


def test_allowed_ratios_on_an_integrated_actuator_is_rejected(tmp_path):
    path = _write(tmp_path, SYNTHETIC.replace("ratio = 9.0", "allowed_ratios = [9.0]", 1))
    with pytest.raises(ConfigError, match=r"motors\.light\.allowed_ratios"):
        D.load_catalogue(path)


# ------------------------------------------------------------------- drive arithmetic


def test_combination_follows_ratio_efficiency_and_reducer_limits(synthetic):
    drives = {d.id: d for d in synthetic.drives()}
    # The bare motor only pairs with the allowed ratio.
    assert set(drives) == {"light", "heavy", "bare+r10"}
    combo = drives["bare+r10"]
    assert combo.mass_kg == pytest.approx(0.7)
    assert combo.continuous_torque_nm == pytest.approx(1.0 * 10 * 0.9)  # under the 20 N m rating
    assert combo.peak_torque_nm == pytest.approx(30.0)  # 4 x 10 x 0.9 = 36, reducer caps at 30
    assert combo.max_speed_radps == pytest.approx(30.0)  # reducer input 300 / 10 < motor 400 / 10
    # Envelope: droop from 36 N m to zero at 40 rad/s, capped at 30, cut at 30 rad/s.
    tau = combo.available_torque(np.array([0.0, 10.0, 20.0, 31.0]))
    np.testing.assert_allclose(tau, [30.0, 27.0, 18.0, 0.0])
    light = drives["light"]
    np.testing.assert_allclose(light.available_torque([0.0, 15.0, 30.0]), [30.0, 15.0, 0.0])
    assert light.max_power_w() == pytest.approx(30.0 * 30.0 / 4)  # T0 w0 / 4 at half speed


def test_pareto_front_dominates_every_sample():
    rng = np.random.default_rng(3)
    w, tau = rng.normal(size=500), rng.normal(size=500)
    front = np.array(D.pareto_front(w, tau))
    assert len(front) < 40
    for wi, ti in zip(np.abs(w), np.abs(tau), strict=True):
        assert np.any((front[:, 0] >= wi) & (front[:, 1] >= ti))


@pytest.mark.parametrize(
    "case", ["smooth", "ties", "one speed", "few", "an infinite speed", "tiny span"]
)
def test_pareto_front_is_the_sorted_definitions_with_the_speed_bins(case):
    """The binned prefilter (issue #21) keeps exactly the front of the plain sort."""
    rng = np.random.default_rng(4)
    n = 3 if case == "few" else 20_000
    w, tau = rng.normal(0, 5, n), rng.normal(0, 10, n)
    if case == "ties":
        w, tau = np.round(w, 1), np.round(tau, 1)
    elif case == "one speed":
        w[:] = -2.0
    elif case == "an infinite speed":
        w[7] = np.inf
    elif case == "tiny span":  # 256 / span overflows
        w[:] = 0.0
        w[::2] = 5e-324
    a, t = np.abs(w), np.abs(tau)
    order = np.lexsort((-t, -a))  # the definition: fastest first, then highest torque
    running = np.concatenate(([-1.0], np.maximum.accumulate(t[order])[:-1]))
    keep = t[order] > running
    expected = tuple(zip(a[order][keep].tolist(), t[order][keep].tolist(), strict=True))
    assert D.pareto_front(w, tau) == expected
    assert len(expected) >= 1


# --------------------------------------------------------------------------- selection


def test_picks_the_lightest_feasible_drive(synthetic):
    s = D.select(_req(peak=10.0, rms=4.0, speed=5.0), synthetic, 1.5, 1.2)
    assert s.covered and s.drive.id == "light"  # 0.5 kg beats 0.7 and 1.5 kg
    assert s.feasible == 3
    assert s.margins.peak == pytest.approx(30.0 / 15.0 - 1.0)
    assert s.margins.continuous == pytest.approx(10.0 / 6.0 - 1.0)
    assert s.margins.speed == pytest.approx(30.0 / 6.0 - 1.0)
    # Peak 25 N m needs 37.5: only the heavy actuator has it.
    s = D.select(_req(peak=25.0), synthetic, 1.5, 1.2)
    assert s.covered and s.drive.id == "heavy"


def test_safety_factor_changes_the_choice(synthetic):
    req = _req(peak=18.0, rms=5.0, speed=5.0, power=10.0)
    assert D.select(req, synthetic, 1.5, 1.2).drive.id == "light"  # 27 <= 30
    assert D.select(req, synthetic, 2.0, 1.2).drive.id == "heavy"  # 36 > 30 (and > combo's 30)
    # Speed 18 rad/s: x1.0 every drive is fast enough and the lightest wins; x1.2 (21.6) rules
    # the 20 rad/s heavy one out; x1.7 (30.6) rules out everything.
    fast = _req(peak=5.0, rms=2.0, speed=18.0, power=10.0)
    assert D.select(fast, synthetic, 1.5, 1.0).feasible == 3
    assert D.select(fast, synthetic, 1.5, 1.2).feasible == 2
    slow = D.select(fast, synthetic, 1.5, 1.7)
    assert not slow.covered and "speed 30.00 rad/s < 30.60 rad/s" in slow.shortfalls[0]


def test_uncovered_joint_is_reported_with_shortfall(synthetic):
    req = _req(peak=200.0, rms=50.0, speed=5.0)
    s = D.select(req, synthetic, 1.5, 1.2)
    assert not s.covered
    assert s.feasible == 0
    assert s.drive.id == "heavy"  # closest: largest worst margin
    text = " ".join(s.shortfalls)
    assert "peak torque 100.0 N m < 300.0 N m" in text
    assert "continuous torque 40.0 N m < 75.0 N m" in text
    assert dict(s.passing)["peak"] == 0


def test_envelope_rejects_a_torque_the_drive_has_not_at_that_speed(synthetic):
    # Peak, RMS, speed and power each pass on the light actuator, but 5 N m at 20 rad/s does
    # not: with the factors 7.5 N m are needed at 24 rad/s, where its droop leaves 6 N m.
    req = _req(peak=12.0, rms=4.0, speed=20.0, power=100.0, points=[(20.0, 5.0), (0.0, 12.0)])
    light = {d.id: d for d in synthetic.drives()}["light"]
    m = D.evaluate(light, req, 1.5, 1.2)
    assert min(m.peak, m.speed, m.continuous, m.power) > 0
    assert m.envelope == pytest.approx(6.0 / 7.5 - 1.0)
    assert m.envelope_worst_point == (20.0, 5.0)
    # The geared combination keeps 14.4 N m at 24 rad/s (its droop ends at 40 rad/s).
    s = D.select(req, synthetic, 1.5, 1.2)
    assert s.covered and s.drive.id == "bare+r10"
    # Without the time series only the summary checks apply and the light actuator passes.
    no_series = _req(peak=12.0, rms=4.0, speed=20.0, power=100.0)
    s = D.select(no_series, synthetic, 1.5, 1.2)
    assert s.drive.id == "light" and s.margins.envelope is None


def test_factors_out_of_range_are_rejected(synthetic):
    with pytest.raises(ConfigError, match="valid range"):
        D.select(_req(), synthetic, 0.8, 1.2)
    with pytest.raises(ConfigError, match="speed factor"):
        D.select(_req(), synthetic, 1.5, math.nan)


# ---------------------------------------------------------------------- sweep results


def _joints(scale: float) -> dict:
    return {
        j: {
            "peak_Nm": 10 * scale,
            "rms_Nm": 3 * scale,
            "peak_speed_radps": 4.0 + scale,
            "peak_power_W": 20 * scale,
        }
        for j in JOINTS
    }


def test_sweep_takes_the_worst_ok_variant_and_reports_failures(tmp_path, synthetic):
    path = tmp_path / "sweep.json"
    data = [
        {"name": "slow", "status": "ok", "joints": _joints(1.0)},
        {"name": "fast", "status": "ok", "joints": _joints(1.5)},
        {"name": "broken", "status": "failed", "error": "diverged at t = 1.2 s"},
        # A row as scripts/sweep.py writes it: integer id, parameter values, empty error.
        {"id": 0, "values": {"speed": 0.6}, "status": "failed", "error": ""},
    ]
    data[0]["joints"]["RR_knee"]["peak_speed_radps"] = 99.0  # one quantity from another variant
    path.write_text(json.dumps(data))
    reqs = D.load_requirements(path)
    assert reqs.kind == "sweep" and reqs.ok_variants == 2
    assert reqs.failed_variants == (
        D.FailedVariant("broken", "diverged at t = 1.2 s"),
        D.FailedVariant("#0 (speed=0.6)", "no reason recorded"),
    )
    knee = reqs.requirements[JOINTS.index("RR_knee")]
    assert knee.peak_torque_nm == 15.0 and knee.peak_speed_radps == 99.0
    assert dict(knee.worst_case_from) == {
        "peak_torque_nm": "fast",
        "rms_torque_nm": "fast",
        "peak_speed_radps": "slow",
        "peak_power_w": "fast",
    }
    roles = D.role_requirements(reqs.requirements)
    assert dict(roles["knee"].worst_case_from)["peak_speed_radps"] == "RR_knee in slow"
    res = D.size_drives(reqs, synthetic)
    table = D.format_table(res)
    assert "broken: diverged at t = 1.2 s" in table
    assert "UNCOVERED" in table  # 99 rad/s is beyond everything
    assert "reflected-inertia term J N^2 qdd could NOT be included" in table
    assert D.result_to_dict(res)["inertia_included"] is False
    assert D.result_to_dict(res)["failed_variants"][0] == {
        "name": "broken",
        "reason": "diverged at t = 1.2 s",
    }


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        ({"not": "a list"}, "list of variants"),
        ([{"status": "maybe"}], "variant[0].status = 'maybe'"),
        ([{"status": "failed"}], "no ok variant"),
        ([{"name": "a", "status": "ok", "joints": {}}], "joint 'FL_abduction' missing"),
    ],
)
def test_malformed_sweep_is_a_config_error(tmp_path, content, expected):
    path = tmp_path / "sweep.json"
    path.write_text(json.dumps(content))
    with pytest.raises(ConfigError) as exc:
        D.load_requirements(path)
    assert expected in str(exc.value)


def test_bad_joint_figure_is_named(tmp_path):
    joints = _joints(1.0)
    joints["FL_hip"]["rms_Nm"] = -2.0
    path = tmp_path / "sweep.json"
    path.write_text(json.dumps([{"name": "v", "status": "ok", "joints": joints}]))
    with pytest.raises(ConfigError, match=r"v: joints\.FL_hip\.rms_Nm"):
        D.load_requirements(path)


# --------------------------------------------------------------------- a real short run


@pytest.mark.parametrize(("window", "key"), [("whole", "whole_run"), ("steady", "joints")])
def test_run_requirements_match_the_summary(short_run, window, key):
    reqs = D.load_requirements(short_run, window)
    summary = json.loads((short_run / "summary.json").read_text())
    assert reqs.kind == "run" and len(reqs.requirements) == 12 and reqs.window == window
    for r in reqs.requirements:
        s = summary[key][r.name]
        assert r.peak_torque_nm == s["peak_Nm"]
        assert r.samples > 0 and r.operating_points
        # The time series over the steady window reproduces the summary's peaks.
        assert max(t for _, t in r.operating_points) == pytest.approx(s["peak_Nm"], rel=1e-9)
        assert max(w for w, _ in r.operating_points) == pytest.approx(
            s["peak_speed_radps"], rel=1e-9
        )
        # The series behind the inertia term covers the same window; J = 0 changes nothing.
        assert r.series is not None and r.series.time.shape == (r.samples,)
        assert D.with_inertia(r, 0.0) is r
        assert D.with_inertia(r, 1e-9).peak_torque_nm == pytest.approx(s["peak_Nm"], rel=1e-6)


def test_size_drives_main_writes_json_and_csv(size_drives, short_run, capsys):
    assert size_drives.main([str(short_run)]) == 0
    out = capsys.readouterr().out
    assert "Per role" in out and "wrote json" in out
    assert "need peak   SF x peak |tau + J_refl qdd|" in out  # the key says what is in it
    assert "Where each role's peak comes from" in out
    assert "inertia unknown" in out and "DAMIAO DM-J8009-2EC" in out
    doc = json.loads((short_run / "drives.json").read_text())
    assert doc["inertia_included"] is True
    for s in doc["joints"] + doc["roles"]:
        w = s["with_inertia"]
        assert w["reflected_inertia_kgm2"] == pytest.approx(s["drive"]["reflected_inertia_kgm2"])
        assert w["peak_sample"] is not None or not w["included"]
        assert s["required"]["peak_torque_nm"] == pytest.approx(1.5 * w["peak_torque_nm"])
    # The 64:1 actuator's reflected inertia raises the hips' requirement well above the
    # rigid-body one (the 9:1 ones barely move it).
    ak = D.load_catalogue().drives()
    ak80_64 = next(d for d in ak if d.id == "cubemars_ak80_64")
    hip = D.role_requirements(D.load_requirements(short_run).requirements)["hip"]
    loaded = D.with_inertia(hip, ak80_64.reflected_inertia_kgm2)
    assert loaded.peak_torque_nm > 1.1 * hip.peak_torque_nm
    assert loaded.rms_torque_nm > 1.1 * hip.rms_torque_nm
    assert [s["name"] for s in doc["joints"]] == list(JOINTS)
    assert [s["name"] for s in doc["roles"]] == ["abduction", "hip", "knee"]
    assert doc["safety_factor"] == 1.5 and doc["speed_factor"] == 1.2
    for s in doc["joints"]:
        assert s["drive"] is not None  # chosen, or the closest candidate when uncovered
        assert s["covered"] or s["shortfalls"]
    with (short_run / "drives.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["name"] for r in rows if r["group"] == "joint"] == list(JOINTS)
    assert len(rows) == 15
    assert all(float(r["peak_torque_incl_inertia_nm"]) > 0 for r in rows)


# 2: the knees get the 45-character MG8016-6 Duo; 3: the knees are uncovered.
@pytest.mark.parametrize("factor", ["2", "3"])
def test_printed_table_fits_100_columns_and_names_every_drive(
    size_drives, short_run, tmp_path, capsys, factor
):
    argv = [str(short_run), "--safety-factor", factor, "--out", str(tmp_path)]
    assert size_drives.main(argv) == 0
    out = capsys.readouterr().out
    too_wide = [line for line in out.splitlines() if len(line) > 100]
    assert not too_wide
    doc = json.loads((tmp_path / "drives.json").read_text())
    labels = {s["drive"]["label"] for s in doc["joints"] + doc["roles"]}
    assert max(len(x) for x in labels) > 40  # one the old 40-character column cut
    for label in labels:
        assert label in out
    # The bare motors' labels are the catalogue's longest (88 characters with the reducer).
    cat = D.load_catalogue()
    bare = D.Catalogue({k: m for k, m in cat.motors.items() if m.kind == "bare"}, cat.reducers)
    res = D.size_drives(D.load_requirements(short_run), bare)
    table = D.format_table(res)
    assert max(len(line) for line in table.splitlines()) <= 100
    assert max(len(s.drive.label) for s in res.roles) > 80
    for s in res.joints + res.roles:
        assert s.drive.label in table


def test_size_drives_main_out_and_factors(size_drives, short_run, tmp_path, capsys):
    out = tmp_path / "sized"
    assert size_drives.main([str(short_run), "--safety-factor", "1.0", "--out", str(out)]) == 0
    doc = json.loads((out / "drives.json").read_text())
    assert doc["safety_factor"] == 1.0
    capsys.readouterr()


@pytest.mark.parametrize(
    "argv",
    [
        ["/nonexistent/run"],
        ["{run}", "--safety-factor", "0.5"],
        ["{run}", "--speed-factor", "inf"],
        ["{run}", "--catalogue", "/nonexistent/drives.toml"],
        ["{run}", "--safety-factor", "lots"],
    ],
)
def test_size_drives_bad_input_is_one_line_and_exit_2(size_drives, short_run, capsys, argv):
    argv = [a.replace("{run}", str(short_run)) for a in argv]
    assert size_drives.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")


def test_strict_exits_1_when_uncovered(size_drives, tmp_path, capsys):
    path = tmp_path / "sweep.json"
    path.write_text(json.dumps([{"name": "big", "status": "ok", "joints": _joints(50.0)}]))
    catalogue = tmp_path / "drives.toml"
    catalogue.write_text(SYNTHETIC)
    argv = [str(path), "--catalogue", str(catalogue)]
    assert size_drives.main(argv) == 0
    assert "UNCOVERED" in capsys.readouterr().out
    assert size_drives.main([*argv, "--strict"]) == 1
    assert (tmp_path / "drives.json").exists() and (tmp_path / "drives.csv").exists()


# ------------------------------------------------------------------ reflected inertia

# Three integrated actuators for the inertia tests: a light high-ratio drive (J_refl =
# 4e-5 x 50^2 = 0.1 kg m^2), a heavier low-ratio one (1e-4 x 6^2 = 0.0036 kg m^2) and one whose
# inertia is not in the catalogue. Figures invented for easy arithmetic.
INERTIA_CATALOGUE = """
[motors.geared]
name = "Geared 50:1"
kind = "integrated"
mass_kg = 0.8
continuous_torque_nm = 60.0
peak_torque_nm = 100.0
max_speed_radps = 20.0
ratio = 50.0
rotor_inertia = 4e-5
source = "test fixture"

[motors.qdd]
name = "QDD 6:1"
kind = "integrated"
mass_kg = 1.2
continuous_torque_nm = 50.0
peak_torque_nm = 70.0
max_speed_radps = 40.0
ratio = 6.0
rotor_inertia = 1e-4
source = "test fixture"

[motors.nodata]
name = "No-data QDD"
kind = "integrated"
mass_kg = 2.0
continuous_torque_nm = 100.0
peak_torque_nm = 200.0
max_speed_radps = 40.0
ratio = 9.0
source = "test fixture"
"""

H = 0.0005  # log step [s], as the runs record
OMEGA = 2 * math.pi * 10.0  # 10 Hz: a large acceleration (A w^2) at a modest speed (A w)
AMP = 0.075  # [rad]: qdot amplitude 4.71 rad/s, qdd amplitude 296 rad/s^2


@pytest.fixture()
def inertia_cat(tmp_path) -> D.Catalogue:
    path = tmp_path / "inertia.toml"
    path.write_text(INERTIA_CATALOGUE)
    return D.load_catalogue(path)


def _sine(torque_amp: float, name: str = "FL_hip") -> D.Requirement:
    """q = A sin(wt) over 10 whole periods, tau = torque_amp x (-sin wt) (in phase with qdd)."""
    t = np.arange(-20, 2020) * H  # 20 samples either side, so the window is central-differenced
    v = AMP * OMEGA * np.cos(OMEGA * t)
    tau = -torque_amp * np.sin(OMEGA * t)
    return D.requirement_from_series(name, t, v, tau, window=(0.0, 1.0 - H))


def test_joint_acceleration_is_a_central_difference():
    t = np.arange(0, 400) * H
    v = np.column_stack([np.cos(OMEGA * t), t**2])
    a = D.joint_acceleration(t, v)
    # Interior: (v[i+1] - v[i-1]) / 2h, which is exact for a parabola and carries the factor
    # sin(wh) / (wh) on a sinusoid.
    np.testing.assert_allclose(a[1:-1, 1], 2 * t[1:-1], rtol=1e-12)
    sinc = math.sin(OMEGA * H) / (OMEGA * H)
    np.testing.assert_allclose(a[1:-1, 0], -OMEGA * np.sin(OMEGA * t[1:-1]) * sinc, atol=1e-9)
    assert a[0, 1] == pytest.approx((v[1, 1] - v[0, 1]) / H)  # one-sided at the ends
    with pytest.raises(ConfigError, match="increase strictly"):
        D.joint_acceleration(np.array([0.0, 1.0, 1.0]), np.zeros(3))


def test_inertia_term_on_a_sinusoid_matches_the_analytic_value():
    req = _sine(40.0)
    assert req.samples == 2000  # 10 whole periods
    assert req.peak_torque_nm == pytest.approx(40.0, rel=1e-12)
    j = 0.1
    # Discrete central difference of Aw cos(wt): -Aw^2 sin(wt) x sin(wh)/(wh).
    qdd_amp = AMP * OMEGA**2 * math.sin(OMEGA * H) / (OMEGA * H)
    assert qdd_amp == pytest.approx(AMP * OMEGA**2, rel=2e-4)  # the continuous value
    total = 40.0 + j * qdd_amp  # in phase: the amplitudes add
    loaded = D.with_inertia(req, j)
    assert loaded.reflected_inertia_kgm2 == j
    assert loaded.peak_torque_nm == pytest.approx(total, rel=1e-9)
    assert loaded.rms_torque_nm == pytest.approx(total / math.sqrt(2), rel=1e-9)
    assert loaded.peak_power_w == pytest.approx(total * AMP * OMEGA / 2, rel=1e-9)
    assert loaded.peak_speed_radps == pytest.approx(AMP * OMEGA, rel=1e-12)
    p = loaded.peak_sample
    assert p.rigid_nm + p.inertia_nm == pytest.approx(math.copysign(total, p.rigid_nm))
    assert p.inertia_nm == pytest.approx(j * p.accel_radps2)
    # Operating points are (speed, torque incl. inertia) pairs on the ellipse
    # (w / Aw)^2 + (tau / total)^2 = 1, not the corner (peak speed, peak torque).
    pts = np.array(loaded.operating_points)
    np.testing.assert_allclose(
        (pts[:, 0] / (AMP * OMEGA)) ** 2 + (pts[:, 1] / total) ** 2, 1.0, atol=1e-3
    )
    assert pts[:, 1].max() == pytest.approx(total) and pts[:, 0].max() == pytest.approx(4.712, 1e-3)

    # Against the load (tau in anti-phase with qdd) the inertia term subtracts: signed sum.
    anti = D.with_inertia(_sine(-40.0), j)
    assert anti.peak_torque_nm == pytest.approx(abs(40.0 - j * qdd_amp), rel=1e-9)
    assert anti.peak_torque_nm < 40.0 < total


def test_high_ratio_drive_covering_the_rigid_torque_but_not_the_total_is_rejected(inertia_cat):
    req = _sine(40.0)
    drives = {d.id: d for d in inertia_cat.drives()}
    geared = drives["geared"]
    assert geared.reflected_inertia_kgm2 == pytest.approx(0.1)
    # Rigid-body requirement only (no series): the light geared drive covers 1.5 x 40 = 60 N m.
    rigid_only = dataclasses.replace(req, series=None)
    s = D.select(rigid_only, inertia_cat)
    assert s.covered and s.drive.id == "geared"
    # With the series its 0.1 kg m^2 adds 29.6 N m in phase: 1.5 x 69.6 = 104.4 > 100 N m.
    m = D.evaluate(geared, req, 1.5, 1.2)
    assert m.peak == pytest.approx(100.0 / (1.5 * (40.0 + 0.1 * AMP * OMEGA**2)) - 1, abs=2e-4)
    assert m.peak < 0 and m.continuous < 0
    s = D.select(req, inertia_cat)
    assert s.covered and s.drive.id == "qdd"  # heavier, but its 0.0036 kg m^2 adds only 1 N m
    assert s.need.peak_torque_nm == pytest.approx(40.0 + 0.0036 * AMP * OMEGA**2, rel=1e-3)
    assert s.requirement.peak_torque_nm == pytest.approx(40.0)  # the measured one is kept
    assert s.inertia_unknown == ("No-data QDD",)
    # The same drive reported uncovered names the inertia in its shortfall.
    only_geared = D.Catalogue({"geared": inertia_cat.motors["geared"]}, {}, "x")
    s = D.select(req, only_geared)
    assert not s.covered
    assert any("incl. reflected inertia 0.1 kg m^2" in x for x in s.shortfalls)


def test_drive_without_inertia_data_is_evaluated_and_flagged(inertia_cat):
    # 80 N m: 1.5 x 80 = 120 N m is beyond the two drives with data; the one without covers.
    reqs = D.RequirementSet(tuple(_sine(80.0, j) for j in JOINTS), "synthetic", "run")
    res = D.size_drives(reqs, inertia_cat)
    assert all(s.covered and s.drive.id == "nodata" for s in res.joints + res.roles)
    assert res.joints[0].need.reflected_inertia_kgm2 == 0.0  # no term could be added
    table = D.format_table(res)
    rows = [line for line in table.splitlines() if line.startswith(("FL_hip", "hip "))]
    # The key column marks the drive, the legend names it, the key says what the mark means.
    assert len(rows) == 2 and all(r.split("|")[1].split()[0] == "D1*" for r in rows)
    assert "  D1*  No-data QDD" in table.splitlines()
    assert "'*': the catalogue lacks (part of) its inertia" in table
    assert "order 4 x No-data QDD for the hip joints" in table
    doc = D.result_to_dict(res, inertia_cat)
    assert doc["joints"][0]["drive"]["inertia_missing"] == ["motor rotor"]


# ------------------------------------------------------------ a run that simulated a rotor


def _logged(torque_amp: float, j_run: float, name: str = "FL_hip") -> D.Requirement:
    """The :func:`_sine` joint as a run with a rotor J_run logs it: tau_rigid + J_run qdd,
    with the acceleration the (Euler) simulation applied, (v[k+1] - v[k]) / h."""
    t = np.arange(-20, 2020) * H
    v = AMP * OMEGA * np.cos(OMEGA * t)
    applied = np.append(np.diff(v), v[-1] - v[-2]) / H
    tau = -torque_amp * np.sin(OMEGA * t) + j_run * applied
    return D.requirement_from_series(
        name, t, v, tau, window=(0.0, 1.0 - H), simulated_inertia=j_run
    )


QDD_AMP = AMP * OMEGA**2 * math.sin(OMEGA * H) / (OMEGA * H)  # central-difference amplitude


@pytest.mark.parametrize("j_refl", [0.1, 0.05, 0.02, 0.0])
def test_a_run_with_a_rotor_adds_only_the_inertia_it_did_not_simulate(j_refl):
    j_run = 0.05
    run = _logged(40.0, j_run)
    # As simulated, the torque already holds J_run qdd: about 40 + 0.05 x 296 = 54.8 N m.
    assert run.simulated_inertia_kgm2 == run.reflected_inertia_kgm2 == j_run
    loaded = D.with_inertia(run, j_refl)
    # tau_run + (J_refl - J_run) qdd, with the acceleration the run applied: the rigid torque
    # plus J_refl qdd, not tau_run + J_refl qdd again (which would be 40 + 0.15 x 296 = 84.4
    # N m for J_refl = 0.1). J_refl < J_run takes the simulated rotor's surplus off.
    ser = run.series
    total = -40.0 * np.sin(OMEGA * ser.time) + j_refl * ser.step_accel
    assert loaded.peak_torque_nm == pytest.approx(np.abs(total).max(), rel=1e-9)
    assert loaded.rms_torque_nm == pytest.approx(np.sqrt(np.mean(total**2)), rel=1e-9)
    assert loaded.peak_power_w == pytest.approx(np.abs(total * ser.speed).max(), rel=1e-9)
    if j_refl == j_run:  # the drive the run simulated: its torque as simulated
        assert loaded.peak_torque_nm == pytest.approx(run.peak_torque_nm, rel=1e-12)
    if j_refl == 0.0:  # no rotor: the rigid 40 N m exactly
        assert loaded.peak_torque_nm == pytest.approx(40.0, rel=1e-9)
    # The operating points are those of the logged torque with J_refl in place of J_run.
    front = D.pareto_front(ser.speed, ser.torque + (j_refl - j_run) * ser.step_accel)
    np.testing.assert_array_equal(loaded.operating_points, front)
    assert loaded.reflected_inertia_kgm2 == j_refl and loaded.simulated_inertia_kgm2 == j_run
    # The peak sample splits into the rigid-body torque (logged minus J_run qdd) and J_refl qdd.
    p = loaded.peak_sample
    k = int(np.argmin(np.abs(ser.time - p.time_s)))
    assert p.accel_radps2 == ser.step_accel[k]
    assert p.rigid_nm == pytest.approx(-40.0 * np.sin(OMEGA * ser.time[k]), rel=1e-9)
    assert p.inertia_nm == pytest.approx(j_refl * p.accel_radps2)
    assert p.rigid_nm + p.inertia_nm == pytest.approx(
        math.copysign(loaded.peak_torque_nm, p.rigid_nm)
    )


def test_a_role_loads_each_leg_with_its_own_simulated_rotor():
    # Legs that simulated different rotors (a hand-edited summary may say so).
    runs = {"FL": 0.0, "FR": 0.02, "RL": 0.05, "RR": 0.1}
    legs = [_logged(10.0 * (k + 1), j, f"{leg}_hip") for k, (leg, j) in enumerate(runs.items())]
    role = D.role_requirements(legs)["hip"]
    assert role.simulated_inertia_kgm2 == 0.1  # the largest, a label only
    loaded = D.with_inertia(role, 0.03)
    # Each leg: its rigid torque plus 0.03 qdd, whatever rotor it simulated.
    ser = legs[0].series
    per_leg = [-10.0 * (k + 1) * np.sin(OMEGA * ser.time) + 0.03 * ser.step_accel for k in range(4)]
    assert loaded.peak_torque_nm == pytest.approx(max(np.abs(x).max() for x in per_leg), rel=1e-9)
    assert dict(loaded.worst_case_from)["peak_torque_nm"] == "RR_hip"
    # 0.03 is off every leg's rotor by more than 20% of the larger (FR: 0.01 / 0.03 = 33%);
    # 0.11 is within 20% of RR's 0.1 only.
    assert [j for j, _ in D.rotor_mismatch(role, 0.03)] == ["FL_hip", "FR_hip", "RL_hip", "RR_hip"]
    assert [j for j, _ in D.rotor_mismatch(role, 0.11)] == ["FL_hip", "FR_hip", "RL_hip"]


def test_sizing_a_rotor_run_does_not_double_count_and_notes_a_far_rotor(inertia_cat):
    drives = {d.id: d for d in inertia_cat.drives()}
    geared = drives["geared"]
    # The run simulated the geared drive's own 0.1 kg m^2: its check is the simulated torque,
    # 1.5 x 69.6 = 104.4 > 100 N m, as for the rigid run plus its J qdd (not 40 + 2 x 29.6).
    run = _logged(40.0, geared.reflected_inertia_kgm2)
    m = D.evaluate(geared, run, 1.5, 1.2)
    assert m.peak == pytest.approx(D.evaluate(geared, _sine(40.0), 1.5, 1.2).peak, rel=1e-9)
    assert m.peak == pytest.approx(100.0 / (1.5 * (40.0 + 0.1 * QDD_AMP)) - 1, rel=1e-9)
    reqs = D.RequirementSet(tuple(_logged(40.0, 0.1, j) for j in JOINTS), "synthetic", "run")
    res = D.size_drives(reqs, inertia_cat)
    hip = next(s for s in res.roles if s.name == "hip")
    assert hip.covered and hip.drive.id == "qdd"
    # 0.1 simulated, 0.0036 chosen: the rotor is taken off, the 6:1 drive's put in.
    assert hip.need.peak_torque_nm == pytest.approx(40.0 + 0.0036 * QDD_AMP, rel=1e-6)
    table = D.format_table(res)
    assert (
        "the run simulated rotors, J_run [kg m2]: abduction 0.1000, hip 0.1000, knee 0.1000"
        in table
    )
    notes = [line for line in table.splitlines() if line.lstrip().startswith("~ ")]
    assert len(notes) == 15  # every joint and role: 0.0036 is 96% off 0.1
    assert "J_run 0.1000 simulated vs J_refl 0.0036" in notes[0]
    doc = D.result_to_dict(res, inertia_cat)
    assert doc["simulated_inertia_kgm2"]["RR_knee"] == 0.1
    assert doc["roles"][1]["rotor_mismatch"][0] == {
        "joint": "FL_hip",
        "simulated_inertia_kgm2": 0.1,
    }
    assert doc["roles"][1]["measured"]["simulated_inertia_kgm2"] == 0.1
    # A rotor within 20% of the chosen drive's: no note; a rigid run: no rotor lines at all.
    near = D.RequirementSet(tuple(_logged(40.0, 0.004, j) for j in JOINTS), "synthetic", "run")
    near_table = D.format_table(D.size_drives(near, inertia_cat))
    assert "J_run 0.0040 simulated" in near_table
    assert not [line for line in near_table.splitlines() if line.lstrip().startswith("~ ")]
    rigid = D.RequirementSet(tuple(_sine(40.0, j) for j in JOINTS), "synthetic", "run")
    rigid_res = D.size_drives(rigid, inertia_cat)
    assert "J_run" not in D.format_table(rigid_res)
    assert all(not s["rotor_mismatch"] for s in D.result_to_dict(rigid_res)["roles"])


def test_invalid_inertias_are_refused_with_the_field_and_range():
    with pytest.raises(
        ConfigError, match=r"reflected_inertia_kgm2 = -0\.01; valid range \[0, inf\)"
    ):
        D.with_inertia(_logged(40.0, 0.05), -0.01)
    with pytest.raises(
        ConfigError, match=r"simulated_inertia_kgm2 = -0\.1; valid range \[0, inf\)"
    ):
        D.Requirement("FL_hip", 1.0, 1.0, 1.0, 1.0, simulated_inertia_kgm2=-0.1)
    with pytest.raises(ConfigError, match=r"FL_hip: simulated_inertia = nan; valid range"):
        _logged(40.0, math.nan)


def _summary_only_run(tmp_path: Path, rotor: object = None, drop: bool = False) -> Path:
    """A run directory with a summary.json and no MCAP (no series, so no window needed)."""
    run = tmp_path / "run"
    run.mkdir(exist_ok=True)
    summary: dict = {"joints": _joints(1.0), "whole_run": _joints(1.0)}
    if not drop:
        summary["rotor_inertia_kgm2"] = rotor
    (run / "summary.json").write_text(json.dumps(summary))
    return run


def test_a_summary_without_the_rotor_key_reads_as_a_rigid_run(tmp_path):
    reqs = D.load_requirements(_summary_only_run(tmp_path, drop=True))
    assert [r.simulated_inertia_kgm2 for r in reqs.requirements] == [0.0] * 12
    assert [r.reflected_inertia_kgm2 for r in reqs.requirements] == [0.0] * 12
    rotor = {j: (0.04 if j.endswith("_hip") else 0.0) for j in JOINTS}
    reqs = D.load_requirements(_summary_only_run(tmp_path, rotor))
    got = {r.name: r.simulated_inertia_kgm2 for r in reqs.requirements}
    assert got == rotor
    # Without the MCAP nothing can be added or taken off: the figures stay the simulated ones.
    hip = reqs.requirements[JOINTS.index("FL_hip")]
    assert D.with_inertia(hip, 0.2) is hip


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        (-0.01, "rotor_inertia_kgm2.FL_hip = -0.01 is out of range; valid range [0, 10]"),
        (math.nan, "rotor_inertia_kgm2.FL_hip = nan is not finite; valid range [0, 10]"),
        (math.inf, "rotor_inertia_kgm2.FL_hip = inf is not finite; valid range [0, 10]"),
        ("0.1", "rotor_inertia_kgm2.FL_hip = '0.1'; must be a number, valid range [0, 10]"),
        (True, "rotor_inertia_kgm2.FL_hip = True; must be a number"),
    ],
)
def test_bad_simulated_rotor_inertia_in_the_summary_is_named(tmp_path, value, expected):
    rotor = dict.fromkeys(JOINTS, 0.0)
    rotor["FL_hip"] = value
    run = _summary_only_run(tmp_path, rotor)  # json writes NaN and Infinity, and reads them
    with pytest.raises(ConfigError) as exc:
        D.load_requirements(run)
    assert expected in str(exc.value) and "summary.json" in str(exc.value)


@pytest.mark.parametrize(
    ("rotor", "expected"),
    [
        ([0.0, 0.04, 0.0], "rotor_inertia_kgm2 must be a mapping of the 12 joints"),
        ({"FL_hip": 0.04}, "rotor_inertia_kgm2.FL_abduction missing"),
    ],
)
def test_malformed_simulated_rotor_inertia_is_named(tmp_path, rotor, expected):
    with pytest.raises(ConfigError, match=expected):
        D.load_requirements(_summary_only_run(tmp_path, rotor))


def test_real_run_with_a_rotor_key_corrects_by_the_difference(short_run, tmp_path):
    """The short run's files, relabelled as if its hips had simulated 0.05 kg m^2: the same
    series then reads as tau_run, to which a 0.05 drive adds nothing and a 0.2 one 0.15 qdd,
    with the acceleration the run applied (forward difference)."""
    import shutil

    run = tmp_path / "relabelled"
    shutil.copytree(short_run, run, ignore=shutil.ignore_patterns("*.rrd", "drives.*"))
    summary = json.loads((run / "summary.json").read_text())
    assert summary["rotor_inertia_kgm2"] == dict.fromkeys(JOINTS, 0.0)  # a rigid run says so
    summary["rotor_inertia_kgm2"] = {j: (0.05 if j.endswith("_hip") else 0.0) for j in JOINTS}
    (run / "summary.json").write_text(json.dumps(summary))
    rigid = {r.name: r for r in D.load_requirements(short_run, "steady").requirements}
    relabelled = {r.name: r for r in D.load_requirements(run, "steady").requirements}
    hip, knee = relabelled["RL_hip"], relabelled["RL_knee"]
    assert hip.simulated_inertia_kgm2 == 0.05 and knee.simulated_inertia_kgm2 == 0.0
    same = D.with_inertia(hip, 0.05)
    assert same.peak_torque_nm == pytest.approx(summary["joints"]["RL_hip"]["peak_Nm"], rel=1e-9)
    heavier = D.with_inertia(hip, 0.2)
    ser = hip.series
    total = ser.torque + 0.15 * ser.step_accel
    assert heavier.peak_torque_nm == pytest.approx(np.abs(total).max(), rel=1e-12)
    np.testing.assert_allclose(ser.step_accel[:-1], np.diff(ser.speed) / np.diff(ser.time))
    assert heavier.peak_torque_nm != pytest.approx(
        D.with_inertia(rigid["RL_hip"], 0.2).peak_torque_nm, rel=1e-3
    )
    # The knees simulated no rotor: they add the whole J qdd, as before.
    assert D.with_inertia(knee, 0.2).peak_torque_nm == pytest.approx(
        D.with_inertia(rigid["RL_knee"], 0.2).peak_torque_nm, rel=1e-12
    )
