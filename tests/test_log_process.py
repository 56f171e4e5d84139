"""The log writers in their own process: the same files, and failures that leave none complete."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest
from conftest import spec_for

from quadsim import gait as G
from quadsim import log_process, mcap_log, rerun_log, runner

pytestmark = pytest.mark.skipif(not log_process.available(), reason="needs fork")


def _run(tmp_path, name: str, process: bool, duration: float = 2.0, on_chunk=None, **kw):
    spec = spec_for(G.load_gait("trot"), duration, tmp_path / name, progress=False, **kw)
    spec = dataclasses.replace(spec, logs=dataclasses.replace(spec.logs, process=process))
    return runner.run(spec, on_chunk=on_chunk)


@pytest.mark.parametrize("mode", ["model", "servo"])
def test_the_writer_process_writes_the_same_files(tmp_path, mode):
    here = _run(tmp_path, "here", False, control=mode)
    there = _run(tmp_path, "there", True, control=mode)
    assert here.paths.keys() == there.paths.keys() == {"mcap", "rrd", "summary"}
    # MCAP: byte for byte. Rerun stamps its rows with time-based ids, so two .rrd files of
    # the same record differ in bytes even from one process: their contents are compared.
    assert here.paths["mcap"].read_bytes() == there.paths["mcap"].read_bytes()
    assert here.paths["summary"].read_bytes() == there.paths["summary"].read_bytes()
    a, b = (rerun_log.read_scalars(r.paths["rrd"]) for r in (here, there))
    assert a.keys() == b.keys() and len(a) >= 40
    for key in a:
        for x, y in zip(a[key], b[key], strict=True):
            np.testing.assert_array_equal(x, y)
    assert there.wall_s["mcap_busy"] > 0.0  # the writer's own time comes back


def test_a_writer_failing_mid_run_stops_it_and_leaves_incomplete_files(tmp_path, monkeypatch):
    """The disk fills during the run: the run stops with that error, at the chunk after."""
    real = mcap_log.McapLog.write
    written = []

    def fill_up(self, chunk):
        if chunk.time[0] >= 1.0:
            raise OSError(28, "No space left on device")
        written.append(chunk.time[-1])
        real(self, chunk)

    monkeypatch.setattr(mcap_log.McapLog, "write", fill_up)  # the fork inherits it
    out = tmp_path / "r"
    simulated = []
    # 60 s: the run must outlast the writer process's start (forking, opening both files),
    # which an 8 s run of the compiled loop did not always do in CI (it ended at 7.9995 s).
    with pytest.raises(OSError, match="No space"):
        _run(tmp_path, "r", True, duration=60.0, on_chunk=lambda c: simulated.append(c.time[-1]))
    names = sorted(p.name for p in out.iterdir())
    assert names == ["trot.INCOMPLETE.mcap", "trot.INCOMPLETE.rrd"]
    assert mcap_log.read_mcap(out / "trot.INCOMPLETE.mcap")["time"][-1] < 1.0
    # The run stopped soon after the failure, not at the end of its 60 s.
    assert max(simulated) < 30.0


def test_a_writer_process_that_dies_leaves_no_complete_file(tmp_path, monkeypatch):
    def die(self, chunk):
        os._exit(3)

    monkeypatch.setattr(mcap_log.McapLog, "write", die)
    out = tmp_path / "r"
    with pytest.raises(log_process.LogProcessError, match="died"):
        _run(tmp_path, "r", True, duration=4.0)
    names = sorted(p.name for p in out.iterdir())
    assert names and all(".partial" in n or "INCOMPLETE" in n for n in names), names
    assert "summary.json" not in names
