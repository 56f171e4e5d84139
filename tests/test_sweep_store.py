"""Streaming rows, resuming a study, and a killed sweep losing only what was in flight."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from _flaky import Flaky

from quadsim import sweep
from quadsim.errors import ConfigError
from quadsim.params import REPO_ROOT
from quadsim.sweep.backends import LocalBackend, Lost

SPEC = sweep.SweepSpec(
    axes=(sweep.Axis("speed", 0.3, 0.5, 3), sweep.Axis("payload_mass", 4.0, 8.0, 2)),
    duration=1.5,
)


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole")
    rows = sweep.run_sweep(SPEC, workers=1, progress=False, out=out)
    return out, rows


def test_rows_stream_to_disk_and_the_tables_are_ordered_by_id(whole):
    out, rows = whole
    lines = (out / "rows.jsonl").read_text().splitlines()
    assert sorted(json.loads(x)["id"] for x in lines) == list(range(6))
    assert [r["id"] for r in json.loads((out / "results.json").read_text())] == list(range(6))
    assert json.loads((out / "spec.json").read_text())["variants"] == 6
    assert [r["id"] for r in rows] == list(range(6))


def test_lost_variants_resume_alone_and_give_the_same_table(tmp_path, whole):
    out = tmp_path / "s"
    with pytest.raises(sweep.SweepIncompleteError, match="2 of 6 variants were lost"):
        sweep.run_sweep(SPEC, progress=False, out=out, backend=Flaky(lose={1, 4}))
    assert not (out / "results.json").exists()  # no complete-looking table for a partial study
    assert len((out / "rows.jsonl").read_text().splitlines()) == 4
    again = Flaky()
    sweep.run_sweep(SPEC, progress=False, out=out, resume=True, backend=again)
    assert again.started == [1, 4]
    assert (out / "results.json").read_bytes() == (whole[0] / "results.json").read_bytes()


def test_a_torn_last_line_is_dropped_on_resume(tmp_path, whole):
    out = tmp_path / "s"
    out.mkdir()
    (out / "spec.json").write_text((whole[0] / "spec.json").read_text())
    lines = (whole[0] / "rows.jsonl").read_text().splitlines()
    (out / "rows.jsonl").write_text("\n".join(lines[:3]) + "\n" + lines[3][:40])
    again = Flaky()
    sweep.run_sweep(SPEC, progress=False, out=out, resume=True, backend=again)
    assert len(again.started) == 3
    assert (out / "results.json").read_bytes() == (whole[0] / "results.json").read_bytes()


def test_resume_refuses_another_spec_and_a_used_folder_needs_a_flag(tmp_path, whole):
    out = whole[0]
    other = sweep.SweepSpec(axes=SPEC.axes, duration=2.0)
    with pytest.raises(ConfigError, match=r"differs in spec \(spec fields: duration\)"):
        sweep.run_sweep(other, progress=False, out=out, resume=True, backend=Flaky())
    with pytest.raises(ConfigError, match="--resume runs only the missing"):
        sweep.run_sweep(SPEC, progress=False, out=out, backend=Flaky())
    (out / "rows.jsonl").write_text('{"id": 99}\n')
    with pytest.raises(
        ConfigError, match=r"id 99 is beyond this study.s 6 variants; valid ids \[0, 6\)"
    ):
        sweep.run_sweep(SPEC, progress=False, out=out, resume=True, backend=Flaky())


def test_a_killed_sweep_loses_only_the_variants_in_flight(tmp_path, load_script, capsys):
    out = tmp_path / "killed"
    args = ["--param", "speed=0.2:0.6:5", "--param", "payload_mass=4:8:2", "--duration", "2"]
    args += ["--workers", "2", "--out", str(out), "--quiet", "--no-size"]
    proc = subprocess.Popen(
        [sys.executable, str(REPO_ROOT / "scripts" / "sweep.py"), *args],
        start_new_session=True,  # its own process group: the kill takes its workers too
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    rows = out / "rows.jsonl"
    deadline = time.monotonic() + 60.0
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if rows.exists() and len(rows.read_text().splitlines()) >= 3:
                break
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    before = {
        r["id"]: r
        for r in (json.loads(x) for x in rows.read_text().splitlines() if x.endswith("}"))
    }
    assert 3 <= len(before) < 10, "the sweep finished before it was killed"
    assert not (out / "results.json").exists()
    capsys.readouterr()
    assert load_script("sweep").main([*args, "--resume"]) == 0
    said = capsys.readouterr().out
    assert f"{len(before)} row(s) in {out}, {10 - len(before)} variant(s) to run" in said
    final = json.loads((out / "results.json").read_text())
    assert [r["id"] for r in final] == list(range(10))
    assert all(final[i] == r for i, r in before.items())  # kept, not run again


def _die_once(key, marker_dir):
    """Kill the worker process the first time a key runs (a crash, not an exception)."""
    marker = marker_dir / f"{key}.started"
    if key == 2 and not marker.exists():
        marker.touch()
        os._exit(1)
    if key == 5:
        os._exit(1)  # every time: the variant itself kills its worker
    return key * 10


def test_a_dead_local_worker_breaks_no_study(tmp_path):
    jobs = [(k, (k, tmp_path)) for k in range(6)]
    with LocalBackend(2) as backend:
        got = dict(backend.map_unordered(_die_once, jobs))
    assert {k: v for k, v in got.items() if k != 5} == {0: 0, 1: 10, 2: 20, 3: 30, 4: 40}
    assert isinstance(got[5], Lost) and got[5].suspect  # 3 deaths: a failed row, not a resume


def _poison_first(key):
    """Key 0 kills its worker every time while the others are still running beside it."""
    import time

    if key == 0:
        time.sleep(0.05)
        os._exit(1)
    time.sleep(0.2)
    return key * 10


def test_a_worker_killer_takes_no_innocent_job_down(tmp_path):
    """The jobs running beside a worker killer fail with it: they must run again and pass."""
    jobs = [(k, (k,)) for k in range(6)]
    with LocalBackend(2) as backend:
        got = dict(backend.map_unordered(_poison_first, jobs))
    assert isinstance(got[0], Lost) and got[0].suspect
    assert {k: v for k, v in got.items() if k != 0} == {k: 10 * k for k in range(1, 6)}


def test_overwrite_replaces_a_bigger_study(tmp_path):
    """Old rows are thrown away unread: their ids need not fit the new study."""
    from quadsim.sweep.store import RowStore

    big = RowStore(tmp_path, "sweep", {"n": 10}, "a" * 8, variants=10)
    for k in range(10):
        big.append({"id": k, "status": "ok"})
    big.close()
    with pytest.raises(ConfigError, match="holds 10 row"):
        RowStore(tmp_path, "sweep", {"n": 4}, "b" * 8, variants=4)
    small = RowStore(tmp_path, "sweep", {"n": 4}, "b" * 8, variants=4, overwrite=True)
    assert small.rows == {}
    small.close()
