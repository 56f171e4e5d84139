from __future__ import annotations

import json

import numpy as np
import pytest

from quadsim import sweep
from quadsim.errors import ConfigError
from quadsim.params import JOINTS


def test_grid_is_the_full_product():
    spec = sweep.SweepSpec(
        axes=(sweep.Axis("speed", 0.2, 0.5, 4), sweep.Axis("step_height", 0.04, 0.08, 3))
    )
    v = sweep.variants(spec)
    assert len(v) == 12
    assert sorted({x["speed"] for x in v}) == pytest.approx([0.2, 0.3, 0.4, 0.5])


def test_latin_hypercube_fills_every_stratum_once_and_is_reproducible():
    spec = sweep.SweepSpec(
        axes=(sweep.Axis("speed", 0.2, 0.6), sweep.Axis("friction", 0.3, 0.9)),
        method="lhs",
        samples=50,
        seed=3,
    )
    a, b = sweep.variants(spec), sweep.variants(spec)
    assert a == b
    for name, lo, hi in (("speed", 0.2, 0.6), ("friction", 0.3, 0.9)):
        x = np.array([v[name] for v in a])
        strata = np.floor((x - lo) / (hi - lo) * 50).astype(int)
        assert sorted(strata.tolist()) == list(range(50))


@pytest.mark.parametrize(
    "text",
    [
        "speed",
        "speed=1",
        "speed=a:b",
        "warp=0:1",
        "speed=0.5:0.2",
        "speed=0.2:0.5:0",
        "speed=0.2:0.5:2.5",
    ],
)
def test_bad_axes_are_refused(text):
    with pytest.raises(ConfigError):
        sweep.parse_axis(text)


def test_failed_variant_is_reported_not_fatal():
    spec = sweep.SweepSpec(axes=(sweep.Axis("stance_height", 0.37, 0.60, 2),), duration=1.0)
    rows = sweep.run_sweep(spec, workers=1, progress=False)
    assert [r["status"] for r in rows] == ["ok", "failed"]
    assert "out of reach" in rows[1]["error"]


def test_cli_parallel_run_writes_tables(tmp_path, load_script):
    out = tmp_path / "sw"
    code = load_script("sweep").main(
        [
            "--param",
            "speed=0.3:0.5:2",
            "--param",
            "payload_mass=4:9:2",
            "--duration",
            "2",
            "--workers",
            "2",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    rows = json.loads((out / "results.json").read_text())
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)
    assert set(rows[0]["joints"]) == set(JOINTS)
    assert set(rows[0]["rotor_inertia_kgm2"].values()) == {0.0}  # the default robot has none
    # A heavier payload needs more knee torque at the same speed.
    by = {(r["values"]["speed"], r["values"]["payload_mass"]): r for r in rows}
    assert (
        by[(0.5, 9.0)]["joints"]["RL_knee"]["rms_Nm"]
        > by[(0.5, 4.0)]["joints"]["RL_knee"]["rms_Nm"]
    )
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert "RL_knee.peak_Nm" in header and "speed" in header


def test_cli_bad_input_exit_2(tmp_path, load_script):
    cli = load_script("sweep")
    assert cli.main(["--out", str(tmp_path / "x")]) == 2
    assert cli.main(["--param", "speed=0.2:0.5", "--workers", "0", "--out", str(tmp_path)]) == 2
