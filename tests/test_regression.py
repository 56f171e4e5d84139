"""The paper's claims (section 4.3) as regression tests on the default trot.

The default trot runs under the model controller (its torques are the robot's, not a servo
tuning's); the paper's own condition, trot_paper, keeps its motion drivers (servos) and guards
claim 2, the singular touchdown. Claims our physics does not reproduce are kept as strict
xfails (a pass would be reported as a failure, so they cannot silently flip); the evidence is
in docs/results.md and docs/control.md.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from quadsim import analysis, sim
from quadsim import gait as G
from quadsim import model as qmodel
from quadsim.dynamics import fixed_trunk_model
from quadsim.params import JOINTS, LEGS, REPO_ROOT

GOLDEN = REPO_ROOT / "tests" / "data" / "trot_envelope.json"
PAPER_LEGS = ("FR", "RL")
ALL_LEGS = ("FL", "FR", "RL", "RR")
KNOWN = "known difference from the paper, see docs/results.md"


@pytest.fixture(scope="module")
def geoms(scene):
    return sim.leg_geometries(scene)


def _claims(rec, params, geoms, legs):
    return {c.name: c for c in analysis.paper_claims(rec, params.mass.total, geoms, legs)}


@pytest.fixture(scope="module", params=[PAPER_LEGS, ALL_LEGS], ids=["FR+RL", "all legs"])
def claims(request, trot_record, params, geoms):
    return _claims(trot_record, params, geoms, request.param)


def _check(claims, name):
    c = claims[name]
    assert c.holds, f"{name}: {c.value}"


def test_singular_windows_are_rare(claims):
    _check(claims, "singular windows cover <= 5% of the time")


@pytest.mark.parametrize("role", ["hip", "knee"])
def test_support_torque_exceeds_swing_torque(claims, role):
    _check(claims, f"{role}: support mean |tau| > swing mean |tau|")


@pytest.mark.xfail(
    strict=True,
    reason="force-controlled legs follow their loads: the rear legs carry more (RL_knee 14.4 "
    "vs FR_knee 10.5 N m peak) and their knees differ by 1.7-1.9 deg RMS (docs/control.md)",
)
def test_diagonal_pairs_move_identically(claims):
    _check(claims, "diagonal legs move identically (RMS < 1 deg)")


def test_feet_carry_the_weight(claims):
    _check(claims, "feet carry the weight within 2%")


def test_walks(claims):
    _check(claims, "walks at the commanded speed within 10%")


def test_hip_within_25nm_outside_singular_windows(claims):
    _check(claims, "hip |tau| <= 25 N m outside singular windows")


def test_knee_within_50nm_outside_singular_windows(claims):
    _check(claims, "knee |tau| <= 50 N m outside singular windows")


@pytest.mark.xfail(strict=True, reason=KNOWN + " (default trot never reaches |J| = 0)")
@pytest.mark.parametrize("role", ["hip", "knee"])
def test_cycle_peak_at_end_of_swing_singular(claims, role):
    _check(claims, f"{role}: each cycle's peak at the end of swing, singular")


@pytest.mark.parametrize("part", ["joints", "whole_run"])
def test_golden_envelope(trot_record, part):
    golden = json.loads(GOLDEN.read_text())
    window = None if part == "joints" else slice(None)
    now = analysis.envelope(trot_record, window)
    assert set(golden[part]) == set(JOINTS)
    drift = {}
    for joint, ref in golden[part].items():
        for key, value in ref.items():
            rel = abs(now[joint][key] - value) / value
            if rel > 0.05:
                drift[f"{part}.{joint}.{key}"] = f"{value:.3f} -> {now[joint][key]:.3f}"
    assert not drift, (
        f"envelope drifted > 5% (python scripts/update_envelope.py if intended): {drift}"
    )


def test_paper_gait_has_singular_windows(scene, geoms):
    g = G.load_gait("trot_paper")
    rec = sim.run(scene, g, 2.5)
    events, mask = analysis.singular_events(rec, geoms)
    after = [e for e in events if e.t_start > g.start_time]
    assert len(after) >= 4
    for i, leg in enumerate(LEGS):
        st = rec.stance[:, i]
        landed = rec.time[1:][~st[:-1] & st[1:]]
        landed = landed[landed > g.start_time]
        mine = [e for e in after if e.leg == leg]
        # Every touchdown of the paper's gait is singular, and every window is a touchdown.
        assert len(landed) >= 2
        for td in landed:
            assert any(e.t_start <= td <= e.t_end for e in mine), (leg, td)
        for e in mine:
            assert any(e.t_start <= td <= e.t_end for td in landed), (leg, e)
            # Independently of |J|: the knee is within 3 deg of straight inside the window.
            w = (rec.time >= e.t_start) & (rec.time <= e.t_end)
            knee = np.abs(rec.q[w, JOINTS.index(f"{leg}_knee")]).min()
            assert np.degrees(knee) < 3.0, (leg, e)


def _fails(rec, params, geoms):
    return {name for name, c in _claims(rec, params, geoms, ALL_LEGS).items() if not c.holds}


def test_checks_fail_for_legs_in_the_air(params):
    model = fixed_trunk_model()
    rec = sim.run(model, G.load_gait("trot"), 8.0, check_fall=False)
    failed = _fails(rec, params, sim.leg_geometries(model))
    assert {"feet carry the weight within 2%", "walks at the commanded speed within 10%"} <= failed


def test_checks_fail_for_a_robot_lying_on_the_ground(scene, params, geoms):
    model = scene.__copy__()
    model.actuator_gainprm[:, 0] *= 0.01
    model.actuator_biasprm[:, 1:3] *= 0.01
    qmodel.set_consistent_damping(model)
    rec = sim.run(model, G.load_gait("trot"), 8.0, check_fall=False)
    assert rec.trunk_pos[-1, 2] < 0.2  # it is down (standing, the trunk centre is at 0.43 m)
    failed = _fails(rec, params, geoms)
    assert "walks at the commanded speed within 10%" in failed
    assert "feet carry the weight within 2%" in failed


@pytest.mark.xfail(
    strict=True,
    reason=KNOWN + " (trot_paper: windows cover 25.2% of the gait after its start, 5 s run)",
)
def test_paper_gait_singular_windows_cover_at_most_5_percent(scene, geoms):
    # The default trot has no singular window at all, so the coverage check only bites here.
    g = G.load_gait("trot_paper")
    rec = sim.run(scene, g, 5.0)
    _, mask = analysis.singular_events(rec, geoms)
    assert mask[rec.time >= g.start_time].mean() <= 0.05


@pytest.fixture(scope="module")
def paper_claims(scene, params, geoms):
    """The paper's own condition (gaits/trot_paper.toml): straight leg at every touchdown."""
    rec = sim.run(scene, G.load_gait("trot_paper"), 8.0)
    return _claims(rec, params, geoms, ALL_LEGS)


@pytest.mark.parametrize("role", ["hip", "knee"])
def test_paper_gait_peaks_at_the_singular_end_of_swing(paper_claims, role):
    """Claim 2 of the paper: the largest torque of each cycle at the end of swing, |J| = 0."""
    _check(paper_claims, f"{role}: each cycle's peak at the end of swing, singular")


def test_paper_gait_diagonal_pairs_move_identically(paper_claims):
    """The paper's trot drives both legs of a pair with the same motion: so must the model."""
    _check(paper_claims, "diagonal legs move identically (RMS < 1 deg)")


def test_paper_gait_walks_and_carries_its_weight(paper_claims):
    _check(paper_claims, "walks at the commanded speed within 10%")
    _check(paper_claims, "feet carry the weight within 2%")


@pytest.mark.parametrize("role", ["hip", "knee"])
def test_paper_gait_torques_within_the_papers_bounds(paper_claims, role):
    """Claim 3 on the paper's own gait: hip within 25 N m, knee within 50 N m, outside the
    singular windows (the paper sizes its drives "except for Jacobi singular state")."""
    bound = {"hip": 25, "knee": 50}[role]
    _check(paper_claims, f"{role} |tau| <= {bound} N m outside singular windows")
