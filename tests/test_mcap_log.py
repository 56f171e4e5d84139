"""The MCAP writer against the reference reader and an independent per-message encoding."""

from __future__ import annotations

import numpy as np
import orjson
import pytest
from mcap.reader import make_reader

from quadsim import gait as G
from quadsim import mcap_log, sim
from quadsim.errors import SimulationError
from quadsim.params import JOINTS, LEGS


@pytest.fixture(scope="module")
def record(scene):
    return sim.run(scene, G.load_gait("trot"), 1.3)


def _reference(topic: str, rec: sim.Record, k: int) -> bytes:
    """Message k as one orjson call on a dict would write it, field by field."""
    if topic == "/joint_states":
        body = {
            "name": list(JOINTS),
            "position": rec.q[k].tolist(),
            "velocity": rec.qd[k].tolist(),
            "effort": rec.torque[k].tolist(),
        }
    elif topic == "/foot_contacts":
        body = {
            "name": list(LEGS),
            "normal_force": rec.foot_force[k].tolist(),
            "in_contact": rec.contact[k].tolist(),
        }
    elif topic == "/gait_phase":
        body = {
            "name": list(LEGS),
            "stance": rec.stance[k].tolist(),
            "phase": rec.phase[k].tolist(),
        }
    else:
        body = {
            "position": rec.trunk_pos[k].tolist(),
            "orientation": rec.trunk_quat[k].tolist(),
            "linear_velocity": rec.trunk_linvel[k].tolist(),
            "angular_velocity": rec.trunk_angvel[k].tolist(),
        }
    return orjson.dumps(body)


@pytest.fixture(scope="module")
def written(record, tmp_path_factory):
    """The record written in uneven chunks, as a run with odd chunk lengths would."""
    path = tmp_path_factory.mktemp("mcap") / "r.mcap"
    log = mcap_log.McapLog(path, {"gait": "trot"})
    for lo, hi in ((0, 1), (1, 777), (777, 2000), (2000, len(record))):
        log.write(record.slice(slice(lo, hi)))
    return log.close(ok=True)


def test_messages_are_the_reference_json(record, written):
    with written.open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for topic in mcap_log.TOPICS:
            seen = 0
            for _, _, message in reader.iter_messages(topics=[topic]):
                k = seen
                assert message.data == _reference(topic, record, k), (topic, k)
                assert message.log_time == message.publish_time == round(record.time[k] * 1e9)
                assert message.sequence == k
                seen += 1
            assert seen == len(record), topic


def test_summary_and_indexes(record, written):
    with written.open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        stats = summary.statistics
        assert stats.message_count == 4 * len(record)
        assert set(stats.channel_message_counts.values()) == {len(record)}
        assert stats.chunk_count == 4 == len(summary.chunk_indexes)
        assert stats.message_start_time == 0
        assert stats.message_end_time == round(record.time[-1] * 1e9)
        assert [m.name for m in reader.iter_metadata()] == ["quadsim"]
        # Time-ordered reading goes through the chunk and message indexes.
        times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=True)]
        assert times == sorted(times) and len(times) == 4 * len(record)
        # A time window returns only its messages.
        lo, hi = round(record.time[700] * 1e9), round(record.time[899] * 1e9)
        window = list(reader.iter_messages(topics=["/joint_states"], starting_at=lo, ending_at=hi))
        assert len(window) == 200


def test_read_back_equals_the_record(record, written):
    data = mcap_log.read_mcap(written)
    assert data["complete"]
    for key, name in (("effort", "torque"), ("position", "q"), ("in_contact", "contact")):
        np.testing.assert_array_equal(data[key], getattr(record, name))
    np.testing.assert_array_equal(data["trunk_angular_velocity"], record.trunk_angvel)


def test_non_finite_values_are_refused(record, tmp_path):
    bad = record.slice(slice(0, 10))
    bad.torque = bad.torque.copy()
    bad.torque[4, 3] = np.nan
    log = mcap_log.McapLog(tmp_path / "bad.mcap")
    with pytest.raises(SimulationError, match=r"non-finite torque at t = 0\.0020 s"):
        log.write(bad)
    assert log.close(ok=False).name == "bad.INCOMPLETE.mcap"


def test_a_chunk_cut_short_leaves_the_file_whole(record, tmp_path):
    """An I/O error part way through a chunk (full disk, say): the chunk and its index are
    dropped, so the file reads back whole up to the last chunk that was written."""
    log = mcap_log.McapLog(tmp_path / "cut.mcap")
    log.write(record.slice(slice(0, 20)))
    real = log._file

    class FailsOnThirdWrite:
        writes = 0

        def __getattr__(self, name):
            return getattr(real, name)

        def write(self, data):
            FailsOnThirdWrite.writes += 1
            if FailsOnThirdWrite.writes == 3:  # the chunk and one index header are out
                raise OSError(28, "No space left on device")
            return real.write(data)

    log._file = FailsOnThirdWrite()
    with pytest.raises(OSError, match="No space"):
        log.write(record.slice(slice(20, 40)))
    log._file = real
    path = log.close(ok=False)
    for recover in (False, True):
        data = mcap_log.read_mcap(path, recover=recover)
        assert len(data["time"]) == 20 and data["complete"]
    with path.open("rb") as f:
        stats = make_reader(f, validate_crcs=True).get_summary().statistics
    assert stats.message_count == 4 * 20 and stats.chunk_count == 1
