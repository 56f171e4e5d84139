from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import spec_for

from quadsim import gait as G
from quadsim import mcap_log, rerun_log, runner
from quadsim.params import JOINTS, LEGS

RERUN = [sys.executable, "-m", "rerun"]


@pytest.fixture(scope="module")
def run_trot(load_script):
    return load_script("run_trot")


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    result = runner.run(spec_for(G.load_gait("trot"), 3.0, out, progress=False))
    return result, out


def test_main_writes_three_files(run_trot, tmp_path, capsys):
    out = tmp_path / "r"
    assert run_trot.main(["--duration", "2", "--out", str(out), "--quiet"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["summary.json", "trot.mcap", "trot.rrd"]
    summ = json.loads((out / "summary.json").read_text())
    for key in ("duration_s", "timestep_s", "distance_m", "mean_speed_mps", "commanded_speed_mps"):
        assert key in summ
    assert summ["duration_s"] == 2.0
    assert set(summ["joints"]) == set(JOINTS)
    for j in summ["joints"].values():
        assert {"peak_Nm", "p95_Nm", "rms_Nm", "support_mean_abs_Nm", "swing_mean_abs_Nm"} <= set(j)
    assert "wrote mcap" in capsys.readouterr().out


def test_mcap_holds_the_record(short_run):
    result, out = short_run
    rec = result.record
    data = mcap_log.read_mcap(out / "trot.mcap")
    assert data["complete"]
    assert data["topics"] == {t: len(rec) for t in mcap_log.TOPICS} | {
        t: 1 for t in mcap_log.STATIC_TOPICS
    }
    np.testing.assert_array_equal(data["effort"], rec.torque)
    np.testing.assert_array_equal(data["position"], rec.q)
    np.testing.assert_array_equal(data["normal_force"], rec.foot_force)
    np.testing.assert_array_equal(data["trunk_orientation"], rec.trunk_quat)
    np.testing.assert_allclose(data["time"], rec.time, atol=1e-12)


def test_mcap_messages_are_joint_states(short_run):
    from mcap.reader import make_reader

    from quadsim import cdr

    _, out = short_run
    with (out / "trot.mcap").open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        encodings = {c.topic: c.message_encoding for c in summary.channels.values()}
        assert encodings == dict.fromkeys((*mcap_log.TOPICS, *mcap_log.STATIC_TOPICS), "cdr")
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        _, channel, message = next(reader.iter_messages(topics=["/joint_states"]))
        js = mcap_log.MESSAGES["/joint_states"].decode(message.data)
        assert js["effort"].shape == (1, 12)
        assert message.data.count(b"FL_abduction\0") == 1  # the names are in the message
        _, _, message = next(reader.iter_messages(topics=["/robot_description"]))
        assert "<robot" in cdr.decode_string(message.data)


def test_rerun_checks_both_files(short_run):
    _, out = short_run
    assert (
        subprocess.run(
            [*RERUN, "mcap", "check", str(out / "trot.mcap")], capture_output=True
        ).returncode
        == 0
    )
    assert (
        subprocess.run(
            [*RERUN, "rrd", "verify", str(out / "trot.rrd")], capture_output=True
        ).returncode
        == 0
    )


def test_rrd_holds_the_record(short_run):
    result, out = short_run
    rec = result.record
    series = rerun_log.read_scalars(out / "trot.rrd")
    for j, joint in enumerate(JOINTS):
        t, tau = series[f"/joints/{joint}/torque"]
        np.testing.assert_array_equal(tau, rec.torque[:, j])
        np.testing.assert_allclose(t, rec.time, atol=1e-9)
        _, angle = series[f"/joints/{joint}/angle"]
        np.testing.assert_array_equal(angle, rec.q[:, j])
    assert f"/feet/{LEGS[0]}/normal_force" in series


def test_replay_rebuilds_rrd_from_mcap(short_run, tmp_path, load_script):
    result, out = short_run
    replay = load_script("replay")
    target = tmp_path / "again.rrd"
    assert replay.main([str(out / "trot.mcap"), "--save", str(target)]) == 0
    series = rerun_log.read_scalars(target)
    np.testing.assert_array_equal(
        series["/joints/RL_knee/torque"][1], result.record.torque[:, JOINTS.index("RL_knee")]
    )


def test_blueprint_shows_the_papers_figures():
    joints = [j for _, j in rerun_log.PAPER_FIGURES]
    assert joints == ["FR_hip", "FR_knee", "RL_hip", "RL_knee"]


def test_bad_flags_exit_2_without_files(run_trot, tmp_path, capsys):
    out = tmp_path / "bad"
    for argv in (
        ["--duration", "-1"],
        ["--duration", "nan"],
        ["--gait", "moonwalk"],
        ["--period", "0"],
        ["--bogus"],
    ):
        assert run_trot.main([*argv, "--out", str(out), "--quiet"]) == 2, argv
        assert not out.exists()
    err = capsys.readouterr().err
    assert "error:" in err and "Traceback" not in err


def test_refuses_to_mix_runs(run_trot, tmp_path):
    out = tmp_path / "r"
    assert run_trot.main(["--duration", "1", "--out", str(out), "--quiet", "--no-rerun"]) == 0
    assert run_trot.main(["--duration", "1", "--out", str(out), "--quiet"]) == 2
    assert (
        run_trot.main(["--duration", "1", "--out", str(out), "--quiet", "--overwrite", "--no-mcap"])
        == 0
    )
    # The older run's MCAP is gone, not left beside the new files.
    assert sorted(p.name for p in Path(out).iterdir()) == ["summary.json", "trot.rrd"]


def test_bench_prints_its_figures(load_script, capsys):
    bench = load_script("bench")
    argv = ["--duration", "3", "--rounds", "1", "--skip-memory", "--skip-sweep"]
    assert bench.main(argv) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert re.fullmatch(r"targets: \d of 5 passed", lines[-1]), lines[-1]
    ratios = {}
    for line in lines:
        m = re.match(
            r"(model|servo): (with both logs|without logs): (\d+\.\d+)x raw stepping", line
        )
        if m:
            ratios[m.group(1), m.group(2)] = float(m.group(3))
    # Every mode with and without logs. (Whether a run beats raw stepping is a matter of wall
    # time, which the other test worker disturbs: one CI run measured 0.97x in a 3 s round.)
    assert len(ratios) == 4 and min(ratios.values()) > 0.0, ratios
    floors, cpu = {}, {}
    for line in lines:
        m = re.match(
            r"(model|servo): (with both logs|without logs): CPU time (\d+\.\d+) s .*no less "
            r"than (\d+\.\d+)x raw stepping",
            line,
        )
        if m:
            cpu[m.group(1), m.group(2)] = float(m.group(3))
            floors[m.group(1), m.group(2)] = float(m.group(4))
    # A run's wall time is at least its CPU time spread over the cores (the same interval),
    # and writing both logs is work: CPU time the run without them does not spend.
    assert floors.keys() == ratios.keys()
    assert all(floors[k] <= ratios[k] + 0.01 for k in ratios), (floors, ratios)
    for mode in ("model", "servo"):
        assert cpu[mode, "with both logs"] > cpu[mode, "without logs"] > 0.0, cpu
    assert any("real-time factor" in line for line in lines)
    assert any(line.startswith("  file mcap:") for line in lines)
    verdicts = [line for line in lines if "; target <=" in line]
    kinds = {line.split(":")[0].split(",")[0] for line in verdicts}
    assert kinds == {"model", "servo", "drives in the loop"}
    drives = [line for line in verdicts if line.startswith("drives in the loop")]
    assert len(drives) == 2 and all("x the same run with ideal motors" in d for d in drives)
    assert all(line.endswith(("PASS", "FAIL", "BUSY")) for line in verdicts)
    bad_flags = [["--duration", "0.5"], ["--rounds", "0"], ["--record-every", "0"]]
    for bad in bad_flags:
        name = bad[0]
        assert bench.main(bad) == 2
        err = capsys.readouterr().err
        assert name in err and "valid range" in err and len(err.strip().splitlines()) == 1


def test_bench_check_exits_1_when_a_target_fails(load_script, capsys, monkeypatch):
    bench = load_script("bench")
    from quadsim.commands import bench as bench_mod

    monkeypatch.setitem(bench_mod.TARGETS, "servo", {"logged": 1.0})  # raw stepping itself
    argv = ["--duration", "3", "--rounds", "1", "--mode", "servo", "--skip-memory"]
    argv += ["--skip-sweep", "--skip-drives", "--check"]
    assert bench.main(argv) == 1
    assert capsys.readouterr().out.strip().splitlines()[-1] == "targets: 0 of 1 passed"


def test_bench_busy_machine_is_flagged_not_passed(monkeypatch):
    from quadsim.commands import bench as bench_mod

    walls = {k: 0.0 for k in ("setup", "simulate", "summary", "log_close")}
    rounds = [{"raw": 0.1, "logged": 0.11, "bare": 0.105, "cpu_logged": 0.2, "cpu_bare": 0.15}]
    rounds[0].update(walls=walls, sizes={}, others=0.9)
    args = type("A", (), {"duration": 3.0, "record_every": 1})()
    ok = bench_mod.report("servo", {"rounds": rounds, "busy": True, "others": 0.9}, args)
    assert ok == [False]


def test_no_final_name_when_a_writer_cannot_finish(tmp_path, monkeypatch):
    """The .rrd cannot be finished (disk full, say): the MCAP does not get its final name
    either, and no summary is written."""

    def full_disk(self):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(rerun_log.RrdLog, "close", full_disk)
    out = tmp_path / "r"
    with pytest.raises(OSError, match="No space"):
        runner.run(spec_for(G.load_gait("trot"), 1.5, out, progress=False))
    assert sorted(p.name for p in out.iterdir()) == ["trot.INCOMPLETE.mcap", "trot.rrd.partial"]
    assert mcap_log.read_mcap(out / "trot.INCOMPLETE.mcap")["complete"]


def test_a_writer_that_cannot_start_leaves_no_file(tmp_path, monkeypatch):
    def no_viewer(self, *args, **kwargs):
        raise RuntimeError("cannot start the viewer")

    monkeypatch.setattr(rerun_log.RrdLog, "__init__", no_viewer)
    out = tmp_path / "r"
    with pytest.raises(RuntimeError, match="viewer"):
        runner.run(spec_for(G.load_gait("trot"), 1.5, out, progress=False))
    assert list(out.iterdir()) == []


def test_ctrl_c_exits_130_and_keeps_the_logs_as_incomplete(tmp_path, capsys):
    from quadsim.cli import run_cli

    gait = G.load_gait("trot")
    out = tmp_path / "run"

    def interrupt(chunk):
        if chunk.time[-1] > 1.5:
            raise KeyboardInterrupt

    def job():
        runner.run(spec_for(gait, 4.0, out, progress=False), on_chunk=interrupt)
        return 0

    assert run_cli(job) == 130
    assert "interrupted" in capsys.readouterr().err
    names = sorted(p.name for p in out.iterdir())
    assert names == ["trot.INCOMPLETE.mcap", "trot.INCOMPLETE.rrd"]
