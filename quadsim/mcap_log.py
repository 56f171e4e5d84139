"""MCAP logs of a run, written as rosbag2 writes them: ROS 2 messages in CDR, zstd chunks.

Profile ``ros2``, message encoding ``cdr``, schema encoding ``ros2msg`` with the complete
definitions embedded (:mod:`quadsim.cdr`), so Foxglove, PlotJuggler, Rerun (``rerun mcap
convert``), rosbags and ``ros2 bag`` read the file as a bag. Channels, one message per recorded
sample on each (header stamp and ``log_time`` = simulated time):

* ``/joint_states`` ``sensor_msgs/msg/JointState``: ``name`` (``JOINTS``), ``position``
  [rad], ``velocity`` [rad/s], ``effort`` = the driving torque [N m];
* ``/tf`` ``tf2_msgs/msg/TFMessage``: the trunk in ``world`` and every leg link in its parent
  (``trunk`` -> ``<leg>_housing`` -> ``<leg>_thigh`` -> ``<leg>_calf``), the URDF's frames;
* ``/odom`` ``nav_msgs/msg/Odometry``: the trunk's pose in ``world`` and its twist in the
  trunk frame (``child_frame_id``), as ROS defines it;
* ``/foot_contacts`` ``quadsim_msgs/msg/FootContacts``: ``name`` (legs), ``normal_force``
  [N], ``in_contact``;
* ``/gait_phase`` ``quadsim_msgs/msg/GaitPhase``: ``name`` (legs), ``stance``, ``phase``;
* with drives in the loop only, ``/drive_states`` ``quadsim_msgs/msg/DriveStates``: ``name``
  (JOINTS), ``current`` [A], ``voltage`` [V], ``winding_temperature`` [C], ``electrical_power``
  and ``copper_loss`` [W], ``bus_current`` [A];

and once, at the first sample's time, ``/tf_static`` (each ``<leg>_foot`` in its calf) and
``/robot_description`` ``std_msgs/msg/String`` (the URDF, ``quadsim.urdf``). Inside every chunk
the messages are in log-time order (per sample: the five channels in the order above).

The writer streams: :meth:`McapLog.write` takes each simulated chunk and writes it to disk as
one zstd MCAP chunk, so a run killed by a signal leaves a file readable up to the last
simulated second. While running, the file is ``<name>.mcap.partial``; :meth:`McapLog.close`
renames it to ``<name>.mcap`` on success, or finishes it as ``<name>.INCOMPLETE.mcap`` when the
run failed.
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path
from typing import Any

import numpy as np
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
from mcap.well_known import MessageEncoding
from mcap.writer import MCAP0_MAGIC

from quadsim import cdr
from quadsim.errors import QuadsimError, SimulationError
from quadsim.params import JOINTS, LEGS
from quadsim.robot.frames import LinkFrames, link_frames
from quadsim.sim import Record

_STATIC_QOS = (
    "- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n  deadline:\n"
    "    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n"
    "    nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n"
    "    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false\n"
)
"""The QoS rosbag2 records for a latched topic (transient local): a late subscriber of the
replay still gets /tf_static and /robot_description."""

TOPICS: tuple[str, ...] = ("/joint_states", "/tf", "/odom", "/foot_contacts", "/gait_phase")
"""The channels with one message per sample, in their order inside each sample."""
STATIC_TOPICS: tuple[str, ...] = ("/tf_static", "/robot_description")
"""The channels with one message, at the start."""
TYPES: dict[str, str] = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/odom": "nav_msgs/msg/Odometry",
    "/foot_contacts": "quadsim_msgs/msg/FootContacts",
    "/gait_phase": "quadsim_msgs/msg/GaitPhase",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/robot_description": "std_msgs/msg/String",
    "/drive_states": "quadsim_msgs/msg/DriveStates",
}
"""Message type of every channel."""

DRIVE_TOPIC = "/drive_states"
"""The per-sample channel a run with drives in the loop adds after ``TOPICS``."""

DRIVE_MESSAGE = cdr.Message.of(
    TYPES[DRIVE_TOPIC],
    cdr.Layout()
    .header("")
    .strings(JOINTS)
    .float64("current", 12)
    .float64("voltage", 12)
    .float64("winding_temperature", 12)
    .float64("electrical_power", 12)
    .float64("copper_loss", 12)
    .float64("bus_current"),
)
"""The CDR layout of /drive_states."""

WORLD_FRAME = "world"
"""The fixed frame (REP 103: x forward, y left, z up at the start)."""


def _frames(frames: LinkFrames | None = None) -> list[tuple[str, str]]:
    """(parent, child) of every moving frame of /tf, in message order.

    The base in ``world``, then per leg its three hinge links, each in its parent link (the
    Table-1 robot's names without ``frames``: ``trunk`` -> ``<leg>_housing`` -> ...).
    """
    if frames is None:
        out = [(WORLD_FRAME, "trunk")]
        for leg in LEGS:
            parent = "trunk"
            for link in ("housing", "thigh", "calf"):
                out.append((parent, f"{leg}_{link}"))
                parent = f"{leg}_{link}"
        return out
    out = [(WORLD_FRAME, frames.base)]
    for parents, links in zip(frames.parents, frames.links, strict=True):
        out.extend(zip(parents, links, strict=True))
    return out


FRAMES = _frames()
"""The Table-1 robot's /tf frames."""


def _odom_layout(base: str) -> cdr.Layout:
    odom = cdr.Layout().header(WORLD_FRAME).string(base)
    odom.float64_fixed("position", 3).float64_fixed("orientation", 4)
    odom.float64_fixed("pose_covariance", 36)
    odom.float64_fixed("linear", 3).float64_fixed("angular", 3)
    return odom.float64_fixed("twist_covariance", 36)


def layouts(frames: LinkFrames | None = None) -> dict[str, cdr.Message]:
    """The fixed CDR layout of each per-sample channel, for a robot's frame names."""
    names = _frames(frames)
    base = names[0][1]
    js = cdr.Layout().header("").strings(JOINTS)
    js.float64("position", 12).float64("velocity", 12).float64("effort", 12)
    tf = cdr.Layout().count(len(names))
    for i, (parent, child) in enumerate(names):
        tf.header(parent, prefix=f"t{i}_").string(child)
        tf.float64_fixed(f"t{i}_translation", 3).float64_fixed(f"t{i}_rotation", 4)
    odom = _odom_layout(base)
    fc = cdr.Layout().header("").strings(LEGS).float64("normal_force", 4).bools("in_contact", 4)
    gp = cdr.Layout().header("").strings(LEGS).bools("stance", 4).float64("phase", 4)
    out = {"/joint_states": js, "/tf": tf, "/odom": odom, "/foot_contacts": fc}
    out["/gait_phase"] = gp
    return {topic: cdr.Message.of(TYPES[topic], lay) for topic, lay in out.items()}


MESSAGES = layouts()
"""The fixed CDR layout of each per-sample channel of the Table-1 robot."""


def _paper_names(frames: LinkFrames) -> bool:
    """Whether a robot's frames carry the Table-1 robot's names."""
    return _frames(frames) == FRAMES and frames.feet == tuple(f"{leg}_foot" for leg in LEGS)


def _quat_xyzw(wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo's (w, x, y, z) as ROS's (x, y, z, w)."""
    return wxyz[..., [1, 2, 3, 0]]


def _rotate_to_body(quat_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R^T v for each row: a world-frame vector in the body frame of (w, x, y, z)."""
    w, x, y, z = quat_wxyz.T
    qv = np.stack([x, y, z], axis=1)
    # R^T v = v + 2 w (v x q) + 2 q x (q x v) with q the vector part (conjugate rotation).
    t = 2.0 * np.cross(-qv, v)
    return v + w[:, None] * t + np.cross(-qv, t)


def _rotate_to_world(quat_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R v for each row."""
    w, x, y, z = quat_wxyz.T
    qv = np.stack([x, y, z], axis=1)
    t = 2.0 * np.cross(qv, v)
    return v + w[:, None] * t + np.cross(qv, t)


def _axis_quat_xyzw(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    half = 0.5 * angle
    s = np.sin(half)
    return np.stack([axis[0] * s, axis[1] * s, axis[2] * s, np.cos(half)], axis=-1)


def _mul_xyzw(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Quaternion products a b, (x, y, z, w) order, broadcasting."""
    ax, ay, az, aw = (a[..., i] for i in range(4))
    bx, by, bz, bw = (b[..., i] for i in range(4))
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def _encode(
    rec: Record, stamps: np.ndarray, frames: LinkFrames, messages: dict[str, cdr.Message]
) -> list[np.ndarray]:
    """The five per-sample messages of every sample, each (n, size) uint8, TOPICS order."""
    n = len(rec)
    out = []
    m = messages["/joint_states"]
    a = m.empty(n)
    m.stamp(a, stamps)
    a["position"], a["velocity"], a["effort"] = rec.q, rec.qd, rec.torque
    out.append(a)
    m = messages["/tf"]
    a = m.empty(n)
    simple = frames.simple
    if simple:
        half = 0.5 * rec.q
        c, s = np.cos(half), np.sin(half)
    for i in range(1 + 12):
        m.stamp(a, stamps, prefix=f"t{i}_stamp_")
    a["t0_translation"] = rec.trunk_pos
    a["t0_rotation"] = _quat_xyzw(rec.trunk_quat)
    k = 1
    for leg in range(4):
        for j in range(3):
            col = 3 * leg + j
            a[f"t{k}_translation"] = frames.translation[leg, j]
            if simple:  # about +x, +y, +y of unrotated links: the rotation's two entries
                rot = np.zeros((n, 4))
                rot[:, 0 if j == 0 else 1] = s[:, col]
                rot[:, 3] = c[:, col]
            else:
                turn = _axis_quat_xyzw(frames.axis[leg, j], rec.q[:, col] - frames.ref[leg, j])
                rot = _mul_xyzw(_quat_xyzw(frames.rotation[leg, j]), turn)
            a[f"t{k}_rotation"] = rot
            k += 1
    out.append(a)
    m = messages["/odom"]
    a = m.empty(n)
    m.stamp(a, stamps)
    a["position"], a["orientation"] = rec.trunk_pos, _quat_xyzw(rec.trunk_quat)
    a["linear"] = _rotate_to_body(rec.trunk_quat, rec.trunk_linvel)
    a["angular"] = _rotate_to_body(rec.trunk_quat, rec.trunk_angvel)
    out.append(a)
    m = messages["/foot_contacts"]
    a = m.empty(n)
    m.stamp(a, stamps)
    a["normal_force"], a["in_contact"] = rec.foot_force, rec.contact
    out.append(a)
    m = messages["/gait_phase"]
    a = m.empty(n)
    m.stamp(a, stamps)
    a["stance"], a["phase"] = rec.stance, rec.phase
    out.append(a)
    return [x.view(np.uint8).reshape(n, -1) for x in out]


def _encode_drives(rec: Record, stamps: np.ndarray, drives: Any) -> np.ndarray:
    """/drive_states of every sample, (n, size) uint8."""
    from quadsim.drives.electrical import bus_current, series

    s = series(None, rec, drives)
    m = DRIVE_MESSAGE
    a = m.empty(len(rec))
    m.stamp(a, stamps)
    a["current"], a["voltage"], a["winding_temperature"] = s.current, s.voltage, s.temperature
    a["electrical_power"], a["copper_loss"] = s.power, s.copper
    a["bus_current"] = bus_current(s, drives)
    return a.view(np.uint8).reshape(len(rec), -1)


def static_messages(frames: LinkFrames, urdf: str, stamp: int) -> dict[str, bytes]:
    """The /tf_static and /robot_description messages (CDR) at ``stamp`` [ns]."""
    lay = cdr.Layout().count(4)
    for i in range(4):
        lay.header(frames.links[i][2], prefix=f"t{i}_").string(frames.feet[i])
        lay.float64_fixed(f"t{i}_translation", 3).float64_fixed(f"t{i}_rotation", 4)
    msg = cdr.Message.of(TYPES["/tf_static"], lay)
    a = msg.empty(1)
    for i in range(4):
        msg.stamp(a, np.array([stamp]), prefix=f"t{i}_stamp_")
        a[f"t{i}_translation"] = frames.foot[i]
        a[f"t{i}_rotation"] = (0.0, 0.0, 0.0, 1.0)
    return {"/tf_static": a.tobytes(), "/robot_description": cdr.string_message(urdf)}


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


_LOGGED = (
    "q",
    "qd",
    "torque",
    "foot_force",
    "phase",
    "trunk_pos",
    "trunk_quat",
    "trunk_linvel",
    "trunk_angvel",
)


def _check_finite(rec: Record) -> None:
    """Raise SimulationError at the first non-finite value: refusing beats a corrupt log."""
    for attr in _LOGGED:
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
    to step: docs/performance.md). The files pass ``rerun mcap check``, read back with
    ``mcap.reader`` and open in rosbags' AnyReader (``tests/test_mcap_log.py``).
    """

    def __init__(
        self,
        path: str | Path,
        metadata: dict[str, str] | None = None,
        zstd_level: int = -3,
        *,
        links: LinkFrames | None = None,
        urdf: str = "",
        drives: Any = None,
    ) -> None:
        """Open ``<path>.partial`` and write the header, schemas and channels.

        Args:
          path: The file's final name.
          metadata: Run facts, written as an MCAP Metadata record ``quadsim``.
          zstd_level: Compression level of the chunks.
          links: The robot's link frames (/tf, /tf_static, quadsim.robot.frames); None:
            those of the committed robot (``models/scene.xml``).
          urdf: The robot description (/robot_description).
          drives: The scene's drives in the loop (quadsim.drives.dcmotor.ModelDrives): adds
            /drive_states; None: ideal motors.
        """
        self.path = Path(path)
        self._drives = drives
        self._topics = (*TOPICS, DRIVE_TOPIC) if drives is not None else TOPICS
        self.partial = self.path.with_name(self.path.name + ".partial")
        self.incomplete = self.path.with_name(self.path.stem + ".INCOMPLETE.mcap")
        if links is None:
            from quadsim.model import load_scene

            links = link_frames(load_scene())
        self._links, self._urdf = links, urdf
        self._messages = layouts(links) if not _paper_names(links) else MESSAGES
        # Level -3: a second of CDR messages (5.35 MB) compresses to 0.253 of its size in
        # 3.0 ms; level 1 to 0.233 in 5.4 ms, -7 to 0.282 in 2.7 ms (docs/performance.md).
        self._zstd = zstandard.ZstdCompressor(level=zstd_level)
        self._file = self.partial.open("wb")
        types = sorted({TYPES[t] for t in (*self._topics, *STATIC_TOPICS)})
        self._schemas = [
            Schema(id=i + 1, name=t, encoding="ros2msg", data=cdr.DEFINITIONS[t].encode())
            for i, t in enumerate(types)
        ]
        schema_id = {t: i + 1 for i, t in enumerate(types)}
        self._channels = [
            Channel(
                id=i + 1,
                topic=topic,
                message_encoding=MessageEncoding.CDR,
                schema_id=schema_id[TYPES[topic]],
                metadata={"offered_qos_profiles": _STATIC_QOS} if topic in STATIC_TOPICS else {},
            )
            for i, topic in enumerate((*self._topics, *STATIC_TOPICS))
        ]
        self._sample_channels = self._channels[: len(self._topics)]
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts = {c.id: 0 for c in self._channels}
        self._start_time: int | None = None
        self._end_time = 0
        self._seq = 0
        self.closed = False
        self._broken = False
        self._write_preamble(metadata)

    def _write_preamble(self, metadata: dict[str, str] | None) -> None:
        """Magic, header, schemas, channels and the run's Metadata record."""
        self._file.write(MCAP0_MAGIC)
        builder = RecordBuilder()
        Header(profile="ros2", library="quadsim").write(builder)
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

    def _headers(self, channel_id: int, sizes: int, stamps: np.ndarray, seq: np.ndarray):
        head = np.empty(stamps.size, _MESSAGE_HEADER)
        head["opcode"] = Opcode.MESSAGE
        head["length"] = _MESSAGE_FIXED + sizes
        head["channel_id"] = channel_id
        head["sequence"] = seq & 0xFFFFFFFF
        head["log_time"] = stamps
        head["publish_time"] = stamps
        return head.view(np.uint8).reshape(stamps.size, -1)

    def write(self, rec: Record) -> None:
        """Append one chunk of samples as one zstd MCAP chunk and flush it to disk.

        Messages are in log-time order: per sample, one message of each channel of
        ``TOPICS``; the first chunk starts with the static messages.

        Raises:
          SimulationError: A value is not finite.
        """
        _check_finite(rec)
        n = len(rec)
        if n == 0:
            return
        stamps = np.round(rec.time * 1e9).astype(np.int64)
        blocks: list[np.ndarray] = []
        widths: list[int] = []
        seq = self._seq + np.arange(n)
        payloads = _encode(rec, stamps, self._links, self._messages)
        if self._drives is not None:
            payloads.append(_encode_drives(rec, stamps, self._drives))
        for channel, payload in zip(self._sample_channels, payloads, strict=True):
            head = self._headers(channel.id, payload.shape[1], stamps, seq)
            blocks += [head, payload]
            widths.append(head.shape[1] + payload.shape[1])
        prefix, statics = (
            self._static_prefix(int(stamps[0])) if self._start_time is None else (b"", [])
        )
        rows = np.concatenate(blocks, axis=1)  # sample-major: log-time order
        # The chunk's bytes without a copy, but for the first, which starts with the statics.
        records = memoryview(prefix + rows.tobytes() if prefix else rows.reshape(-1))
        stride = rows.shape[1]
        indexes: list[tuple[int, np.ndarray]] = [
            (cid, np.array([[stamp, off]], dtype="<u8")) for cid, off, stamp in statics
        ]
        start_of = len(prefix) + np.concatenate(([0], np.cumsum(widths[:-1])))
        base = np.arange(n, dtype=np.int64) * stride
        for channel, first in zip(self._sample_channels, start_of, strict=True):
            indexes.append((channel.id, np.column_stack((stamps, base + first)).astype("<u8")))
        start, end = int(stamps.min()), int(stamps.max())
        self._write_whole_chunk(records, start, end, indexes)
        self._count(n, statics, start, end)

    def _static_prefix(self, stamp: int) -> tuple[bytes, list[tuple[int, int, int]]]:
        """The static messages that open the first chunk, and their (channel, offset, stamp)."""
        msgs = static_messages(self._links, self._urdf, stamp)
        parts: list[bytes] = []
        statics: list[tuple[int, int, int]] = []
        for channel in self._channels[len(self._topics) :]:
            body = msgs[channel.topic]
            head = self._headers(
                channel.id, len(body), np.array([stamp], np.int64), np.zeros(1, np.int64)
            )
            statics.append((channel.id, sum(map(len, parts)), stamp))
            parts.append(head.tobytes() + body)
        return b"".join(parts), statics

    def _write_whole_chunk(
        self, records: memoryview, start: int, end: int, indexes: list[tuple[int, np.ndarray]]
    ) -> None:
        """Write a chunk, or nothing: a chunk cut short is truncated away.

        A chunk cut short (full disk, signal) would end the file in a torn record and its index
        in the summary: both are dropped, so the file stays readable up to the last whole
        chunk. If even that fails, the file keeps its .partial name.
        """
        offset, indexed = self._file.tell(), len(self._chunk_indexes)
        try:
            self._write_chunk(records, start, end, indexes)
        except BaseException:
            del self._chunk_indexes[indexed:]
            try:
                self._file.seek(offset)
                self._file.truncate()
            except OSError:
                self._broken = True
            raise

    def _count(self, n: int, statics: list[tuple[int, int, int]], start: int, end: int) -> None:
        """Count a written chunk's messages and times (the summary must match the file)."""
        for channel in self._sample_channels:
            self._counts[channel.id] += n
        for cid, _, _ in statics:
            self._counts[cid] += 1
        self._seq += n
        self._start_time = start if self._start_time is None else min(self._start_time, start)
        self._end_time = max(self._end_time, end)

    def _write_chunk(
        self, records: memoryview, start: int, end: int, indexes: list[tuple[int, np.ndarray]]
    ) -> None:
        builder = RecordBuilder()
        compressed = self._zstd.compress(records)
        Chunk(
            compression="zstd",
            data=compressed,
            message_start_time=start,
            message_end_time=end,
            uncompressed_crc=zlib.crc32(records),
            uncompressed_size=records.nbytes,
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
                uncompressed_size=records.nbytes,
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


def read_metadata(path: str | Path) -> dict[str, str]:
    """The run's ``quadsim`` Metadata record (gait, control mode, terrain, ...), as strings.

    Read from the start of the file, so a killed run's ``.partial`` file has it too; empty if
    the file holds none.
    """
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    with Path(path).open("rb") as f:
        for record in StreamReader(f, emit_chunks=True).records:
            if isinstance(record, Metadata) and record.name == "quadsim":
                return dict(record.metadata)
            if isinstance(record, Chunk):  # written after the metadata: there is none
                break
    return {}


def _odom_for(base: str) -> dict[str, cdr.Message]:
    """The readable channels' layouts for a robot whose base link is ``base``."""
    return {**MESSAGES, "/odom": cdr.Message.of(TYPES["/odom"], _odom_layout(base))}


def read_mcap(path: str | Path, recover: bool = False) -> dict[str, Any]:
    """Read a quadsim MCAP back into arrays (world-frame trunk, MuJoCo's quaternion order).

    Args:
      path: The file.
      recover: Read a file whose writer never finished (killed run): every complete chunk is
        returned and ``complete`` is False.

    Returns:
      ``{"time": (N,), "position", "velocity", "effort": (N, 12), "normal_force": (N, 4),
      "in_contact", "stance", "phase": (N, 4), "trunk_position", "trunk_orientation" (w, x,
      y, z), "trunk_linear_velocity", "trunk_angular_velocity" (world frame), "robot_description":
      str, "complete": bool, "topics": {topic: count}}``, and for a run with drives in the
      loop ``"drives": {"current", "voltage", "winding_temperature", "electrical_power",
      "copper_loss": (N, 12), "bus_current": (N,)}`` (/drive_states).

    Raises:
      QuadsimError: The file cannot be read as a finished quadsim MCAP (``recover`` False).
    """
    path = Path(path)
    data: dict[str, list[bytes]] = {}
    stamps: dict[str, list[int]] = {}
    counts: dict[str, int] = {}
    complete = True
    with path.open("rb") as f:
        try:
            # In file order: the reader's log-time merge (a heap over every message) took
            # half of reading a 22.5 s mission's 225,000 messages; each topic is put in
            # log-time order below, which a quadsim file already is.
            if recover:
                it = NonSeekingReader(f).iter_messages(log_time_order=False)
            else:
                it = make_reader(f).iter_messages(log_time_order=False)
            for _, channel, message in it:
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                data.setdefault(channel.topic, []).append(message.data)
                stamps.setdefault(channel.topic, []).append(message.log_time)
        except Exception as exc:  # a truncated file ends with a reader error
            if not recover:
                raise QuadsimError(
                    f"{path}: cannot read as a finished MCAP ({type(exc).__name__}); "
                    "it may come from a killed run: read it with recover=True"
                ) from None
            complete = False
    for topic, times in stamps.items():
        t = np.asarray(times)
        if np.any(t[1:] < t[:-1]):  # a file another writer interleaved: log-time order
            data[topic] = [data[topic][i] for i in np.argsort(t, kind="stable")]
    per_sample = [counts.get(t, 0) for t in TOPICS]
    n = min(per_sample) if all(per_sample) else 0
    result: dict[str, Any] = {}
    try:
        base = read_metadata(path).get("robot.base", "trunk")
    except Exception:  # not an MCAP at all: the readers below say so
        base = "trunk"
    messages = MESSAGES if base == "trunk" else _odom_for(base)
    try:
        decoded = {
            t: messages[t].decode(b"".join(data[t][:n]))
            for t in TOPICS
            if n and t in data and t != "/tf"
        }
    except ValueError as exc:
        raise QuadsimError(f"{path}: not a quadsim recording ({exc})") from None
    if decoded:
        js, odom = decoded["/joint_states"], decoded["/odom"]
        fc, gp = decoded["/foot_contacts"], decoded["/gait_phase"]
        quat = odom["orientation"][:, [3, 0, 1, 2]]
        result.update(
            time=cdr.stamps_from(js) / 1e9,
            position=js["position"].copy(),
            velocity=js["velocity"].copy(),
            effort=js["effort"].copy(),
            normal_force=fc["normal_force"].copy(),
            in_contact=fc["in_contact"].astype(bool),
            stance=gp["stance"].astype(bool),
            phase=gp["phase"].copy(),
            trunk_position=odom["position"].copy(),
            trunk_orientation=quat,
            trunk_linear_velocity=_rotate_to_world(quat, odom["linear"]),
            trunk_angular_velocity=_rotate_to_world(quat, odom["angular"]),
        )
    else:
        result["time"] = np.zeros(0)
    if n and data.get(DRIVE_TOPIC):
        ds = DRIVE_MESSAGE.decode(b"".join(data[DRIVE_TOPIC][:n]))
        result["drives"] = {
            k: ds[k].copy()
            for k in (
                "current",
                "voltage",
                "winding_temperature",
                "electrical_power",
                "copper_loss",
                "bus_current",
            )
        }
    if data.get("/robot_description"):
        result["robot_description"] = cdr.decode_string(data["/robot_description"][0])
    result["complete"] = complete and n > 0 and len(set(per_sample)) == 1
    result["topics"] = counts
    return result
