"""Optuna over a study's space: seeded, the same on every backend, resumable from its SQLite."""

from __future__ import annotations

import json

import optuna
import pytest
from _flaky import Flaky

from quadsim import sweep
from quadsim.sweep.backends import LocalBackend
from quadsim.sweep.optimize import OptimizeOptions, optimize

SPACE = sweep.SweepSpec(
    axes=(sweep.Axis("leg.hip_x", 0.2, 0.3), sweep.Axis("payload_mass", 4.0, 12.0)),
    duration=3.5,  # leg.hip_x > 0.275 m is outside the trunk: those trials fail, infeasible
    seed=7,
)
OPTIONS = OptimizeOptions(trials=6, batch=3, startup=3)
ARGS = ["--param", "leg.hip_x=0.2:0.3", "--param", "payload_mass=4:12", "--duration", "3.5"]
ARGS += ["--seed", "7", "--trials", "6", "--batch", "3", "--startup", "3", "--quiet"]


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole")
    result = optimize(SPACE, OPTIONS, out, progress=False, backend=LocalBackend(1))
    return out, result


def test_the_best_design_is_the_lightest_feasible_trial(whole):
    out, result = whole
    rows = result.rows
    assert [r["id"] for r in rows] == list(range(6))
    for r in rows:
        failed = r["status"] != "ok"
        assert r["feasible"] == (not failed and r["walks"] and r["constraints"]["drives"] == 0)
        assert (r["constraints"]["failed"] > 0) == failed
    feasible = [r for r in rows if r["feasible"]]
    assert feasible, "no trial walked with covered drives"
    assert result.best["objective"] == min(r["objective"] for r in feasible)
    assert json.loads((out / "best.json").read_text())["best"]["id"] == result.best["id"]
    study = optuna.load_study(study_name="quadsim", storage=result.storage)
    assert len(study.trials) == 6
    assert all(t.state.name == "COMPLETE" and "failed" in t.constraints for t in study.trials)


def test_a_study_lost_mid_batch_resumes_to_the_same_trials(tmp_path, whole):
    out = tmp_path / "o"
    with pytest.raises(sweep.SweepIncompleteError, match="1 trial"):
        optimize(SPACE, OPTIONS, out, progress=False, backend=Flaky(lose={4}))
    again = Flaky()
    optimize(SPACE, OPTIONS, out, resume=True, progress=False, backend=again)
    assert again.started == [4]  # the asked trial is run with its values; none is re-asked
    assert (out / "results.json").read_bytes() == (whole[0] / "results.json").read_bytes()


def test_the_cli_on_dask_gives_the_same_study(tmp_path, whole, load_script):
    cli = load_script("optimize")
    assert cli.main([*ARGS, "--scheduler", "local:2", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "results.json").read_bytes() == (whole[0] / "results.json").read_bytes()
    assert cli.main([*ARGS, "--out", str(tmp_path), "--resume", "--duration", "3"]) == 2


def test_peak_torque_objective_and_bad_options(tmp_path, load_script):
    cli = load_script("optimize")
    args = ["--param", "speed=0.3:0.5", "--duration", "1.5", "--quiet", "--out", str(tmp_path)]
    assert cli.main([*args, "--trials", "2", "--batch", "2", "--objective", "peak_torque"]) == 0
    rows = json.loads((tmp_path / "results.json").read_text())
    for r in rows:
        assert r["objective"] == max(j["peak_Nm"] for j in r["joints"].values())
        assert r["constraints"]["speed"] == 1.0  # 1.5 s: no steady window, so not walking
    assert cli.main([*args, "--trials", "0", "--overwrite"]) == 2
    assert cli.main([*args, "--workers", "3", "--batch", "2", "--overwrite"]) == 2
    assert cli.main([*args, "--objective", "lightest"]) == 2
