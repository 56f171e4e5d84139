"""Rerun recording of a run: torque/angle plots like the paper's Figs. 6-9 beside the 3D robot.

Everything is sent column-wise (``send_columns``) on the duration timeline ``sim_time``:

* ``joints/<joint>/torque`` [N m], ``joints/<joint>/angle`` [rad], ``joints/<joint>/setpoint``;
* ``feet/<leg>/normal_force`` [N];
* ``world/trunk_path`` (the trunk's path) and ``world/<body>`` transforms moving the robot's
  visual meshes (sampled at ``frame_rate``, video-like, to keep files small).

The stored default blueprint shows the 3D view beside the torque and angle of the hip and knee
of FR and RL (the paper's right-front and left-back legs).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from quadsim.params import JOINTS, LEGS
from quadsim.sim import Record, concat

APP_ID = "quadsim"
PAPER_FIGURES = (
    ("Fig. 6: hip, right front (FR)", "FR_hip"),
    ("Fig. 7: knee, right front (FR)", "FR_knee"),
    ("Fig. 8: hip, left back (RL)", "RL_hip"),
    ("Fig. 9: knee, left back (RL)", "RL_knee"),
)


def blueprint() -> rrb.Blueprint:
    """3D view on the left, the paper's four torque/angle figures on the right."""
    plots = []
    for title, joint in PAPER_FIGURES:
        plots.append(
            rrb.Vertical(
                rrb.TimeSeriesView(name=f"{title}: torque [N m]", origin=f"/joints/{joint}/torque"),
                rrb.TimeSeriesView(name=f"{title}: angle [rad]", origin=f"/joints/{joint}/angle"),
            )
        )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="robot", origin="/world"),
            rrb.Grid(*plots),
            column_shares=[2, 3],
        ),
        collapse_panels=True,
    )


def _time_column(t: np.ndarray) -> rr.TimeColumn:
    # Integer nanoseconds: float seconds lose a nanosecond on some samples (shared API notes).
    ns = np.round(np.asarray(t) * 1e9).astype(np.int64)
    return rr.TimeColumn("sim_time", duration=ns.astype("timedelta64[ns]"))


def _visual_geoms(model: mujoco.MjModel) -> list[int]:
    return [
        g
        for g in range(model.ngeom)
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH and model.geom_contype[g] == 0
    ]


def _mesh_arrays(model: mujoco.MjModel, geom: int) -> tuple[np.ndarray, np.ndarray]:
    mid = model.geom_dataid[geom]
    v0, nv = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
    f0, nf = model.mesh_faceadr[mid], model.mesh_facenum[mid]
    return model.mesh_vert[v0 : v0 + nv].copy(), model.mesh_face[f0 : f0 + nf].copy()


def _xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    return np.asarray(quat_wxyz)[..., [1, 2, 3, 0]]


def _log_terrain(rec_stream: rr.RecordingStream, model: mujoco.MjModel) -> None:
    """The terrain's geoms (``terrain_*``, quadsim.terrain) as boxes and height-field meshes."""
    for g in range(model.ngeom):
        name = model.geom(g).name
        if not name.startswith("terrain_"):
            continue
        color = (np.asarray(model.geom_rgba[g]) * 255).astype(np.uint8)
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            rec_stream.log(
                f"world/terrain/{name}",
                rr.Boxes3D(
                    centers=[model.geom_pos[g]],
                    half_sizes=[model.geom_size[g]],
                    quaternions=[rr.Quaternion(xyzw=_xyzw(model.geom_quat[g]))],
                    colors=[color],
                    fill_mode="solid",
                ),
                static=True,
            )
        elif model.geom_type[g] == mujoco.mjtGeom.mjGEOM_HFIELD:
            verts, faces = hfield_mesh(model, g)
            rec_stream.log(
                f"world/terrain/{name}",
                rr.Mesh3D(vertex_positions=verts, triangle_indices=faces, albedo_factor=color),
                static=True,
            )


def hfield_mesh(model: mujoco.MjModel, geom: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) [m] and triangles (m, 3) of a height-field geom's top, world frame.

    MuJoCo's layout: row i of the data at y = -size[1] + 2 size[1] i / (nrow - 1), column j at
    x likewise, height data * size[2] above the geom (an unrotated one, as the terrain's).
    """
    h = model.geom_dataid[geom]
    nrow, ncol = int(model.hfield_nrow[h]), int(model.hfield_ncol[h])
    sx, sy, sz, _ = model.hfield_size[h]
    adr = model.hfield_adr[h]
    z = model.hfield_data[adr : adr + nrow * ncol].reshape(nrow, ncol) * sz
    xs = np.linspace(-sx, sx, ncol)
    ys = np.linspace(-sy, sy, nrow)
    gx, gy = np.meshgrid(xs, ys)
    verts = np.stack([gx, gy, z], axis=-1).reshape(-1, 3) + model.geom_pos[geom]
    idx = np.arange(nrow * ncol).reshape(nrow, ncol)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return verts.astype(np.float32), faces.astype(np.uint32)


def log_static(rec_stream: rr.RecordingStream, model: mujoco.MjModel) -> None:
    """Meshes of the robot (in their bodies) and the ground."""
    rec_stream.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec_stream.log(
        "world/ground",
        rr.Boxes3D(
            centers=[[0.0, 0.0, -0.005]], half_sizes=[[20.0, 20.0, 0.005]], colors=[[90, 95, 100]]
        ),
        static=True,
    )
    _log_terrain(rec_stream, model)
    for g in _visual_geoms(model):
        body = model.body(model.geom_bodyid[g]).name
        name = model.geom(g).name or f"geom{g}"
        verts, faces = _mesh_arrays(model, g)
        rgba = (
            model.mat_rgba[model.geom_matid[g]] if model.geom_matid[g] >= 0 else model.geom_rgba[g]
        )
        path = f"world/{body}/{name}"
        rec_stream.log(
            path,
            rr.Transform3D(translation=model.geom_pos[g], quaternion=_xyzw(model.geom_quat[g])),
            static=True,
        )
        rec_stream.log(
            path,
            rr.Mesh3D(
                vertex_positions=verts,
                triangle_indices=faces,
                albedo_factor=(np.asarray(rgba) * 255).astype(np.uint8),
            ),
            static=True,
        )


def body_poses(model: mujoco.MjModel, qpos: np.ndarray) -> tuple[list[str], np.ndarray, np.ndarray]:
    """World position (N, nbody, 3) and quaternion (N, nbody, 4, wxyz) of every body."""
    data = mujoco.MjData(model)
    names = [model.body(b).name for b in range(1, model.nbody)]
    pos = np.empty((qpos.shape[0], model.nbody - 1, 3))
    quat = np.empty((qpos.shape[0], model.nbody - 1, 4))
    for k, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pos[k] = data.xpos[1:]
        quat[k] = data.xquat[1:]
    return names, pos, quat


class RrdLog:
    """Streaming ``.rrd`` writer: each chunk of a run is sent as it is simulated.

    Args:
      path: Output file.
      model: The scene model (meshes and kinematics).
      sample_period: Time between recorded samples [s] (timestep x record_every).
      frame_rate: Rate of the 3D transforms [Hz]; plots keep every recorded sample.
      recording_id: Fixed id, so the same run gives the same recording.
      spawn: Also stream to a freshly spawned Rerun viewer.
      batch_seconds: Chunks are sent once this much simulated time has gathered [s].
    """

    def __init__(
        self,
        path: str | Path,
        model: mujoco.MjModel,
        *,
        sample_period: float,
        frame_rate: float = 60.0,
        recording_id: str = "quadsim-run",
        spawn: bool = False,
        batch_seconds: float = 5.0,
    ) -> None:
        self.path = Path(path)
        self.model = model
        self._stream = rr.RecordingStream(APP_ID, recording_id=recording_id)
        bp = blueprint()
        self._spawned = spawn
        if spawn:
            # save() alone would replace the viewer's sink: start the viewer without
            # connecting, then send to both it (its default port) and the file.
            self._stream.spawn(connect=False)
            self._stream.set_sinks(rr.GrpcSink(), rr.FileSink(self.path), default_blueprint=bp)
        else:
            self._stream.save(self.path, default_blueprint=bp)
        log_static(self._stream, model)
        self._frame_step = max(1, int(round(1.0 / (frame_rate * sample_period))))
        self._samples = 0
        self._path_points: list[np.ndarray] = []
        # Each send costs ~0.1 ms of Python per series whatever its length: five simulated
        # seconds per send instead of one took a 20 s trot's .rrd from 0.26 to 0.18 s of CPU
        # (docs/performance.md).
        self.batch_samples = max(1, int(round(batch_seconds / sample_period)))
        self._pending: list[Record] = []
        self._pending_samples = 0
        self.closed = False

    def write(self, rec: Record) -> None:
        """Take the samples of one chunk; they are sent with the next full batch."""
        if len(rec) == 0:
            return
        self._pending.append(rec)
        self._pending_samples += len(rec)
        if self._pending_samples >= self.batch_samples:
            self.flush()

    def flush(self) -> None:
        """Send every sample taken so far."""
        if not self._pending:
            return
        rec = self._pending[0] if len(self._pending) == 1 else concat(self._pending)
        self._pending, self._pending_samples = [], 0
        self._send(rec)

    def _send(self, rec: Record) -> None:
        """Send one batch: scalars, and 3D frames at the frame rate."""
        n = len(rec)
        stream = self._stream
        tcol = _time_column(rec.time)
        for j, joint in enumerate(JOINTS):
            for name, arr in (("torque", rec.torque), ("angle", rec.q), ("setpoint", rec.q_ref)):
                stream.send_columns(
                    f"joints/{joint}/{name}",
                    indexes=[tcol],
                    columns=rr.Scalars.columns(scalars=arr[:, j]),
                )
        for i, leg in enumerate(LEGS):
            stream.send_columns(
                f"feet/{leg}/normal_force",
                indexes=[tcol],
                columns=rr.Scalars.columns(scalars=rec.foot_force[:, i]),
            )
        # Frames on the run's own sample grid, whatever the chunk boundaries.
        frames = np.arange((-self._samples) % self._frame_step, n, self._frame_step)
        self._samples += n
        if frames.size == 0:
            return
        names, pos, quat = body_poses(self.model, rec.qpos(self.model, frames))
        fcol = _time_column(rec.time[frames])
        for b, name in enumerate(names):
            stream.send_columns(
                f"world/{name}",
                indexes=[fcol],
                columns=rr.Transform3D.columns(translation=pos[:, b], quaternion=_xyzw(quat[:, b])),
            )
        self._path_points.append(rec.trunk_pos[frames])
        # Wait until this batch is in the file, which bounds the memory the SDK holds. Not
        # with a live viewer: a flush waits for its connection too, and fails when the viewer
        # is gone (the file still gets everything at the end).
        stream.flush(timeout_sec=0 if self._spawned else 1e38)

    def close(self) -> Path:
        """Log the trunk's path and finish the file (footer included).

        Returns:
          The path written.
        """
        if not self.closed:
            self.flush()
            if self._path_points:
                self._stream.log(
                    "world/trunk_path",
                    rr.LineStrips3D(
                        [np.concatenate(self._path_points)], colors=[[255, 140, 0]], radii=[0.004]
                    ),
                    static=True,
                )
            rr.disconnect(recording=self._stream)
            self.closed = True
        return self.path


def write_rrd(
    path: str | Path,
    rec: Record,
    model: mujoco.MjModel,
    *,
    frame_rate: float = 60.0,
    recording_id: str = "quadsim-run",
    spawn: bool = False,
) -> Path:
    """Write a whole record to an ``.rrd`` file with its blueprint (see :class:`RrdLog`).

    Returns:
      The path written.
    """
    period = rec.timestep * rec.meta.get("record_every", 1)
    log = RrdLog(
        path,
        model,
        sample_period=period,
        frame_rate=frame_rate,
        recording_id=recording_id,
        spawn=spawn,
    )
    per = log.batch_samples  # whole batches, as a run sends them
    for k in range(0, len(rec), per):
        log.write(rec.slice(slice(k, k + per)))
    return log.close()


def read_scalars(path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every scalar series of an ``.rrd``: entity path -> (sim_time [s], values), time-sorted."""
    from rerun.chunk import RrdReader  # the reader is only needed to check or replay files

    store = RrdReader(Path(path)).stream().collect()
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for chunk in store.stream():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "Scalars:scalars" not in names or "sim_time" not in names:
            continue
        t = batch.column("sim_time").cast("int64").to_numpy(zero_copy_only=False)
        values = batch.column("Scalars:scalars").flatten().to_numpy(zero_copy_only=False)
        parts.setdefault(str(chunk.entity_path), []).append((t, values))
    out = {}
    for entity, pieces in parts.items():
        t = np.concatenate([p[0] for p in pieces])
        v = np.concatenate([p[1] for p in pieces])
        order = np.argsort(t, kind="stable")
        out[entity] = (t[order] / 1e9, v[order])
    return out
