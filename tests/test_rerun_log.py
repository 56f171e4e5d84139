"""The streaming .rrd writer: the same recording whatever the chunks it is fed."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim import gait as G
from quadsim import rerun_log, sim
from quadsim.params import JOINTS


@pytest.fixture(scope="module")
def record(scene):
    return sim.run(scene, G.load_gait("trot"), 1.5)


def _transform_times(path) -> np.ndarray:
    """sim_time [s] of every trunk pose in the file, sorted."""
    from rerun.chunk import RrdReader

    store = RrdReader(path).stream().collect()
    times = []
    for chunk in store.stream():
        batch = chunk.to_record_batch()
        if str(chunk.entity_path) == "/world/trunk" and "sim_time" in batch.schema.names:
            times.append(batch.column("sim_time").cast("int64").to_numpy(zero_copy_only=False))
    return np.sort(np.concatenate(times)) / 1e9


def test_uneven_chunks_give_the_whole_record(record, scene, tmp_path):
    whole = rerun_log.write_rrd(tmp_path / "whole.rrd", record, scene)
    # Odd chunk lengths and a batch shorter than a chunk: every boundary case of the batching.
    log = rerun_log.RrdLog(
        tmp_path / "streamed.rrd", scene, sample_period=record.timestep, batch_seconds=0.3
    )
    for lo, hi in ((0, 1), (1, 700), (700, 701), (701, 1234), (1234, len(record))):
        log.write(record.slice(slice(lo, hi)))
    streamed = log.close()
    a, b = rerun_log.read_scalars(whole), rerun_log.read_scalars(streamed)
    assert a.keys() == b.keys()
    for j, joint in enumerate(JOINTS):
        t, tau = b[f"/joints/{joint}/torque"]
        np.testing.assert_array_equal(tau, record.torque[:, j])
        np.testing.assert_array_equal(t, a[f"/joints/{joint}/torque"][0])
    # 3D frames at 60 Hz on the run's own sample grid, whatever the chunk boundaries.
    frames = _transform_times(streamed)
    np.testing.assert_array_equal(frames, _transform_times(whole))
    step = round(1 / (60 * record.timestep))
    np.testing.assert_allclose(frames, record.time[::step], atol=1e-9)
