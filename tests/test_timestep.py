"""The timestep study: its change measure and its script."""

from __future__ import annotations

import re

import pytest

from quadsim import timestep


def test_change_is_the_worst_joint_relative_difference():
    fine = timestep.EnvelopeRun(1e-4, {"a": {"peak_Nm": 10.0}, "b": {"peak_Nm": 4.0}}, 0.4, 1.0)
    coarse = timestep.EnvelopeRun(2e-4, {"a": {"peak_Nm": 10.5}, "b": {"peak_Nm": 3.0}}, 0.4, 1.0)
    assert timestep.change(coarse, fine) == {"peak_Nm": pytest.approx(0.25)}


def test_script_prints_the_table(load_script, capsys):
    study = load_script("timestep_study")
    assert study.main(["--largest", "1e-3", "--smallest", "5e-4", "--duration", "2"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"1000\.000 vs\s+500\.000 us: +\d+\.\d / +\d+\.\d / +\d+\.\d %", out), out
    for bad, name in (
        (["--largest", "1e-4", "--smallest", "1e-3"], "--smallest"),
        (["--duration", "0.5"], "--duration"),
    ):
        assert study.main(bad) == 2
        err = capsys.readouterr().err
        assert name in err and len(err.strip().splitlines()) == 1
