"""MCAP logs of a run: JSON messages with JSON schemas, zstd chunks, for Foxglove and friends.

Channels (one message per recorded sample on each, ``log_time`` = simulated time in ns):

* ``/joint_states``: ``name``, ``position`` [rad], ``velocity`` [rad/s], ``effort`` [N m], the
  field names of ROS ``sensor_msgs/JointState``, so ``/joint_states.effort[i]`` plots as usual;
* ``/foot_contacts``: ``name`` (legs), ``normal_force`` [N], ``in_contact``;
* ``/gait_phase``: ``name`` (legs), ``stance``, ``phase`` [0-1];
* ``/trunk``: ``position`` [m], ``orientation`` (w, x, y, z), ``linear_velocity`` [m/s],
  ``angular_velocity`` [rad/s], world frame.

The writer streams: :meth:`McapLog.write` takes each simulated chunk and writes it to disk as
one zstd MCAP chunk, so a run killed by a signal leaves a file readable up to the last
simulated second. While running, the file is ``<name>.mcap.partial``; :meth:`McapLog.close`
renames it to ``<name>.mcap`` on success, or finishes it as ``<name>.INCOMPLETE.mcap`` when the
run failed.
"""

from __future__ import annotations

import json
import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import MCAP0_MAGIC

from quadsim.errors import QuadsimError, SimulationError
from quadsim.params import JOINTS, LEGS
from quadsim.sim import Record

_NUM_ARRAY = {"type": "array", "items": {"type": "number"}}
_BOOL_ARRAY = {"type": "array", "items": {"type": "boolean"}}
_STR_ARRAY = {"type": "array", "items": {"type": "string"}}


def _schema(title: str, props: dict[str, Any]) -> bytes:
    return json.dumps(
        {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": title,
            "type": "object",
            "properties": props,
            "required": sorted(props),
        },
        sort_keys=True,
    ).encode()


SCHEMAS: dict[str, tuple[str, bytes]] = {
    "/joint_states": (
        "quadsim.JointState",
        _schema(
            "quadsim.JointState",
            {
                "name": _STR_ARRAY,
                "position": _NUM_ARRAY,
                "velocity": _NUM_ARRAY,
                "effort": _NUM_ARRAY,
            },
        ),
    ),
    "/foot_contacts": (
        "quadsim.FootContacts",
        _schema(
            "quadsim.FootContacts",
            {"name": _STR_ARRAY, "normal_force": _NUM_ARRAY, "in_contact": _BOOL_ARRAY},
        ),
    ),
    "/gait_phase": (
        "quadsim.GaitPhase",
        _schema(
            "quadsim.GaitPhase", {"name": _STR_ARRAY, "stance": _BOOL_ARRAY, "phase": _NUM_ARRAY}
        ),
    ),
    "/trunk": (
        "quadsim.Trunk",
        _schema(
            "quadsim.Trunk",
            {
                "position": _NUM_ARRAY,
                "orientation": _NUM_ARRAY,
                "linear_velocity": _NUM_ARRAY,
                "angular_velocity": _NUM_ARRAY,
            },
        ),
    ),
}
TOPICS = tuple(SCHEMAS)


@dataclass(frozen=True)
class _Topic:
    """How one channel's JSON message is laid out."""

    name: str
    """Topic, e.g. ``/joint_states``."""
    names: tuple[str, ...] | None
    """The constant ``name`` array of every message (joints or legs), or None."""
    fields: tuple[tuple[str, str], ...]
    """(JSON key, Record attribute) of each array field, in message order."""

    @property
    def separators(self) -> tuple[bytes, ...]:
        """The constant text around the field rows: ``len(fields) + 1`` pieces."""
        keys = [key.encode() for key, _ in self.fields]
        head = b"{" + (b'"name":' + orjson.dumps(list(self.names)) + b"," if self.names else b"")
        seps = [head + b'"' + keys[0] + b'":[']
        seps += [b'],"' + key + b'":[' for key in keys[1:]]
        return (*seps, b"]}")


_TOPICS = (
    _Topic(
        "/joint_states",
        JOINTS,
        (("position", "q"), ("velocity", "qd"), ("effort", "torque")),
    ),
    _Topic("/foot_contacts", LEGS, (("normal_force", "foot_force"), ("in_contact", "contact"))),
    _Topic("/gait_phase", LEGS, (("stance", "stance"), ("phase", "phase"))),
    _Topic(
        "/trunk",
        None,
        (
            ("position", "trunk_pos"),
            ("orientation", "trunk_quat"),
            ("linear_velocity", "trunk_linvel"),
            ("angular_velocity", "trunk_angvel"),
        ),
    ),
)
assert tuple(t.name for t in _TOPICS) == TOPICS

_MESSAGE_HEADER = np.dtype(
    [
        ("opcode", "u1"),
        ("length", "<u8"),
        ("channel_id", "<u2"),
        ("sequence", "<u4"),
        ("log_time", "<u8"),
        ("publish_time", "<u8"),
    ]
)
"""The fixed part of an MCAP Message record (spec: opcode, record length, then the fields);
numpy packs it to 31 bytes, so a whole chunk's headers are one array."""
_MESSAGE_FIXED = _MESSAGE_HEADER.itemsize - 9  # record length counts from channel_id on


def _rows(a: np.ndarray) -> list[bytes]:
    """JSON text of each row of a 2-D array, without its brackets.

    orjson formats the whole array in one call with the shortest round-trip float repr (the
    text a per-row ``orjson.dumps(row.tolist())`` gives). A numeric or boolean array's text
    holds no ``],[`` but between rows, so splitting there yields the rows.
    """
    if a.shape[0] == 0:
        return []
    text = orjson.dumps(np.ascontiguousarray(a), option=orjson.OPT_SERIALIZE_NUMPY)
    return text[2:-2].split(b"],[")


def _check_finite(rec: Record) -> None:
    """Raise SimulationError at the first non-finite value.

    JSON has no NaN (orjson would write null); refusing beats a corrupt log.
    """
    for topic in _TOPICS:
        for _, attr in topic.fields:
            arr = getattr(rec, attr)
            if not np.isfinite(arr).all():
                k = int(np.argmax(~np.isfinite(arr).all(axis=1)))
                raise SimulationError(
                    f"non-finite {attr} at t = {rec.time[k]:.4f} s: refusing to log it",
                    time_s=float(rec.time[k]),
                )


class McapLog:
    """Streaming MCAP writer for one run (see the module docstring for the file names).

    The small records (header, schemas, channels, chunk and summary records) are the ``mcap``
    package's own; the messages of a chunk are assembled from whole arrays instead of one
    ``Writer.add_message`` call each (5 us per message in pure Python, more than MuJoCo takes
    to step: docs/performance.md). The files pass ``rerun mcap check`` and read back with
    ``mcap.reader``.
    """

    def __init__(
        self, path: str | Path, metadata: dict[str, str] | None = None, zstd_level: int = 1
    ) -> None:
        self.path = Path(path)
        self.partial = self.path.with_name(self.path.name + ".partial")
        self.incomplete = self.path.with_name(self.path.stem + ".INCOMPLETE.mcap")
        # Level 1 compresses a 20 s trot's 65 MB of JSON, chunk by chunk, to 0.32 of its size
        # at 490 MB/s; zstd's default level 3 to 0.34 at 200 MB/s; level -1 only to 0.55
        # (measured here, docs/performance.md).
        self._zstd = zstandard.ZstdCompressor(level=zstd_level)
        self._file = self.partial.open("wb")
        self._schemas = [
            Schema(id=i + 1, name=name, encoding=SchemaEncoding.JSONSchema, data=schema)
            for i, (name, schema) in enumerate(SCHEMAS.values())
        ]
        self._channels = [
            Channel(
                id=i + 1,
                topic=topic,
                message_encoding=MessageEncoding.JSON,
                schema_id=i + 1,
                metadata={},
            )
            for i, topic in enumerate(TOPICS)
        ]
        self._separators = [t.separators for t in _TOPICS]
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts = {c.id: 0 for c in self._channels}
        self._start_time: int | None = None
        self._end_time = 0
        self._seq = 0
        self.closed = False
        self._broken = False
        self._file.write(MCAP0_MAGIC)
        builder = RecordBuilder()
        Header(profile="", library="quadsim").write(builder)
        for record in (*self._schemas, *self._channels):
            record.write(builder)
        self._file.write(builder.end())
        if metadata:
            offset = self._file.tell()
            Metadata(name="quadsim", metadata={k: str(v) for k, v in metadata.items()}).write(
                builder
            )
            self._file.write(builder.end())
            self._metadata_indexes.append(
                MetadataIndex(offset=offset, length=self._file.tell() - offset, name="quadsim")
            )
        self._file.flush()

    def write(self, rec: Record) -> None:
        """Append one chunk of samples as one zstd MCAP chunk and flush it to disk.

        Raises:
          SimulationError: A value is not finite.
        """
        _check_finite(rec)
        n = len(rec)
        if n == 0:
            return
        stamps = np.round(rec.time * 1e9).astype(np.int64)
        pieces: list[bytes] = []
        indexes: list[tuple[int, np.ndarray]] = []
        offset = 0  # of the next record inside the chunk's uncompressed records
        for topic, channel, seps in zip(_TOPICS, self._channels, self._separators, strict=True):
            rows = [_rows(getattr(rec, attr)) for _, attr in topic.fields]
            size = sum(map(len, seps)) + sum(
                np.fromiter(map(len, r), dtype=np.int64, count=n) for r in rows
            )
            head = np.empty(n, _MESSAGE_HEADER)
            head["opcode"] = Opcode.MESSAGE
            head["length"] = _MESSAGE_FIXED + size
            head["channel_id"] = channel.id
            head["sequence"] = (self._seq + np.arange(n)) & 0xFFFFFFFF
            head["log_time"] = stamps
            head["publish_time"] = stamps
            raw = head.tobytes()
            width = _MESSAGE_HEADER.itemsize
            # One message = header, separator, row, separator, row, ..., separator.
            per = 2 * len(rows) + 2
            parts: list[bytes | None] = [None] * (per * n)
            parts[0::per] = [raw[i : i + width] for i in range(0, n * width, width)]
            for i, sep in enumerate(seps):
                parts[1 + 2 * i :: per] = [sep] * n
            for i, r in enumerate(rows):
                parts[2 + 2 * i :: per] = r
            pieces.extend(parts)
            record_size = width + size
            starts = offset + np.concatenate(([0], np.cumsum(record_size[:-1])))
            indexes.append((channel.id, np.column_stack((stamps, starts)).astype("<u8")))
            offset += int(record_size.sum())
        records = b"".join(pieces)
        start, end = int(stamps.min()), int(stamps.max())
        offset, indexed = self._file.tell(), len(self._chunk_indexes)
        try:
            self._write_chunk(records, start, end, indexes)
        except BaseException:
            # A chunk cut short (full disk, signal) would end the file in a torn record and
            # its index in the summary: drop both, so the file stays readable up to the last
            # whole chunk. If even that fails, the file keeps its .partial name.
            del self._chunk_indexes[indexed:]
            try:
                self._file.seek(offset)
                self._file.truncate()
            except OSError:
                self._broken = True
            raise
        # Counted only once the chunk is in the file, so the summary matches it.
        for channel in self._channels:
            self._counts[channel.id] += n
        self._seq += n
        self._start_time = start if self._start_time is None else min(self._start_time, start)
        self._end_time = max(self._end_time, end)

    def _write_chunk(
        self, records: bytes, start: int, end: int, indexes: list[tuple[int, np.ndarray]]
    ) -> None:
        builder = RecordBuilder()
        compressed = self._zstd.compress(records)
        Chunk(
            compression="zstd",
            data=compressed,
            message_start_time=start,
            message_end_time=end,
            uncompressed_crc=zlib.crc32(records),
            uncompressed_size=len(records),
        ).write(builder)
        chunk = builder.end()
        chunk_offset = self._file.tell()
        self._file.write(chunk)
        index_offsets: dict[int, int] = {}
        index_start = self._file.tell()
        for channel_id, table in indexes:
            index_offsets[channel_id] = self._file.tell()
            body = table.tobytes()
            # Message Index record: opcode, length, channel_id, byte length of the array.
            self._file.write(
                struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 6 + len(body), channel_id, len(body))
            )
            self._file.write(body)
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=start,
                message_end_time=end,
                chunk_start_offset=chunk_offset,
                chunk_length=len(chunk),
                message_index_offsets=index_offsets,
                message_index_length=self._file.tell() - index_start,
                compression="zstd",
                compressed_size=len(compressed),
                uncompressed_size=len(records),
            )
        )
        # Writing a whole chunk at a time is what makes a killed run readable up to here.
        self._file.flush()

    def _finish(self) -> None:
        """Data end, the summary section and the footer (as ``mcap.writer.Writer.finish``)."""
        builder = RecordBuilder()
        DataEnd(data_section_crc=0).write(builder)
        self._file.write(builder.end())
        summary_start = self._file.tell()
        groups: list[tuple[Opcode, list]] = [
            (Opcode.SCHEMA, self._schemas),
            (Opcode.CHANNEL, self._channels),
            (
                Opcode.STATISTICS,
                [
                    Statistics(
                        attachment_count=0,
                        channel_count=len(self._channels),
                        channel_message_counts=dict(self._counts),
                        chunk_count=len(self._chunk_indexes),
                        message_count=sum(self._counts.values()),
                        message_end_time=self._end_time,
                        message_start_time=self._start_time or 0,
                        metadata_count=len(self._metadata_indexes),
                        schema_count=len(self._schemas),
                    )
                ],
            ),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.METADATA_INDEX, self._metadata_indexes),
        ]
        offsets = []
        for opcode, records in groups:
            group_start = builder.count
            for record in records:
                record.write(builder)
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + group_start,
                    group_length=builder.count - group_start,
                )
            )
        summary_offset_start = summary_start + builder.count
        for record in offsets:
            record.write(builder)
        summary = builder.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc
        )
        self._file.write(summary)
        Footer(
            summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc
        ).write(builder)
        self._file.write(builder.end())
        self._file.write(MCAP0_MAGIC)

    def finish(self) -> None:
        """Write the summary and close the file, still under its ``.partial`` name.

        Raises:
          OSError: The file cannot be finished (a chunk was cut short and could not be
            removed, or the disk is full); it keeps its ``.partial`` name.
        """
        if self.closed:
            return
        if self._broken:
            raise OSError(f"{self.partial}: a chunk could not be written; the file is left as is")
        self._finish()
        self._file.close()
        self.closed = True

    def rename(self, ok: bool) -> Path:
        """Give the finished file its final name, or mark it incomplete.

        Returns:
          The new path.
        """
        final = self.path if ok else self.incomplete
        os.replace(self.partial, final)
        return final

    def discard(self) -> None:
        """Close and delete the file (a run that never started)."""
        self._file.close()
        self.closed = True
        self.partial.unlink(missing_ok=True)

    def close(self, ok: bool = True) -> Path:
        """Finish the file; rename it to its final name, or mark it incomplete.

        Returns:
          The path of the finished file.
        """
        if self.closed:
            return self.path if ok else self.incomplete
        self.finish()
        return self.rename(ok)


def read_mcap(path: str | Path, recover: bool = False) -> dict[str, Any]:
    """Read a quadsim MCAP back into arrays.

    Args:
      path: The file.
      recover: Read a file whose writer never finished (killed run): every complete chunk is
        returned and ``complete`` is False.

    Returns:
      ``{"time": (N,), "position", "velocity", "effort": (N, 12), "normal_force": (N, 4),
      "in_contact", "stance", "phase": (N, 4), "trunk_position", ..., "complete": bool,
      "topics": {topic: count}}``.
    """
    path = Path(path)
    out: dict[str, list] = {}
    counts: dict[str, int] = {}
    complete = True
    fields = {
        "/joint_states": ("position", "velocity", "effort"),
        "/foot_contacts": ("normal_force", "in_contact"),
        "/gait_phase": ("stance", "phase"),
        "/trunk": ("position", "orientation", "linear_velocity", "angular_velocity"),
    }
    times: list[int] = []
    with path.open("rb") as f:
        try:
            if recover:
                reader = NonSeekingReader(f)
                it = reader.iter_messages(log_time_order=False)
            else:
                it = make_reader(f).iter_messages()
            for _, channel, message in it:
                topic = channel.topic
                counts[topic] = counts.get(topic, 0) + 1
                body = json.loads(message.data)
                if topic == "/joint_states":
                    times.append(message.log_time)
                prefix = "trunk_" if topic == "/trunk" else ""
                for key in fields.get(topic, ()):
                    out.setdefault(prefix + key, []).append(body[key])
        except Exception as exc:  # a truncated file ends with a reader error
            if not recover:
                raise QuadsimError(
                    f"{path}: cannot read as a finished MCAP ({type(exc).__name__}); "
                    "it may come from a killed run: read it with recover=True"
                ) from None
            complete = False
    n = min(counts.values()) if counts else 0
    result: dict[str, Any] = {k: np.array(v[:n]) for k, v in out.items()}
    result["time"] = np.array(times[:n], dtype=np.int64) / 1e9
    result["complete"] = complete and bool(counts) and len(set(counts.values())) == 1
    result["topics"] = counts
    return result
