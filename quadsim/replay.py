"""Offline replay: open a saved run in the Rerun viewer, from its ``.rrd`` or its MCAP file."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from quadsim import mcap_log
from quadsim.errors import ConfigError, QuadsimError
from quadsim.gait import Gait
from quadsim.model import load_scene
from quadsim.sim import Record

CANDIDATES = (".rrd", ".mcap", ".INCOMPLETE.rrd", ".INCOMPLETE.mcap", ".mcap.partial")
"""What a run folder's recordings end in, in the order they are preferred (finished first);
the stem is the run's gait or mission (``trot.rrd``, ``standard.mcap``)."""


def find_recording(path: str | Path) -> Path:
    """The recording a run folder holds (finished files first), or ``path`` itself."""
    path = Path(path)
    if path.is_file():
        return path
    if path.is_dir():
        for suffix in CANDIDATES:
            found = sorted(
                p
                for p in path.glob(f"*{suffix}")
                if p.name.split(".", 1)[1] == suffix[1:]  # trot.rrd, not trot.INCOMPLETE.rrd
            )
            if found:
                return found[0]
        raise ConfigError(
            f"{path} holds no recording; looked for <run>{', <run>'.join(CANDIDATES)}"
        )
    raise ConfigError(f"{path}: no such file or folder")


RECORDING_SUFFIXES = (".rrd", ".mcap", ".mcap.partial")
"""Names a recording may have (a killed run leaves ``.mcap.partial``)."""
_FIELDS = ("position", "velocity", "effort", "normal_force", "in_contact", "stance")
_FIELDS += ("trunk_position", "trunk_orientation", "trunk_linear_velocity")
_FIELDS += ("trunk_angular_velocity",)


def check_paths(src: Path, save: Path | None) -> None:
    """Refuse a source that is no recording and a ``--save`` target that cannot be written.

    Raises:
      ConfigError: Naming the argument and what would be valid.
    """
    if not src.name.endswith(RECORDING_SUFFIXES):
        raise ConfigError(
            f"path {src}: not a recording; valid: a run folder or a file ending in "
            f"{', '.join(RECORDING_SUFFIXES)}"
        )
    if save is None:
        return
    if save.suffix != ".rrd":
        raise ConfigError(f"--save {save}: valid: a file name ending in .rrd")
    if save.is_dir():
        raise ConfigError(f"--save {save} is a folder; valid: a file name ending in .rrd")
    if not save.parent.is_dir():
        raise ConfigError(f"--save {save}: folder {save.parent} does not exist")
    if save.resolve() == src.resolve():
        raise ConfigError(f"--save {save} is the recording being read; choose another file")


def is_incomplete(path: Path) -> bool:
    """True for the names a failed or killed run leaves."""
    return path.name.endswith(".partial") or ".INCOMPLETE." in path.name


def record_from_mcap(path: Path) -> tuple[Record, bool]:
    """Rebuild a record from a quadsim MCAP (recovering a killed file); (record, complete)."""
    try:
        data = mcap_log.read_mcap(path, recover=is_incomplete(path))
    except QuadsimError:  # not finished, whatever its name says: read what it holds
        data = mcap_log.read_mcap(path, recover=True)
    n = len(data["time"])
    if n == 0:
        raise ConfigError(f"{path}: no complete chunk of quadsim messages to replay")
    missing = [k for k in _FIELDS if k not in data]
    if missing:
        raise ConfigError(f"{path}: not a quadsim recording (no {missing[0]} messages)")
    t = data["time"]
    dt = float(np.median(np.diff(t))) if n > 1 else 0.0005
    zeros4 = np.zeros((n, 4))
    rec = Record(
        time=t,
        q=data["position"],
        qd=data["velocity"],
        torque=data["effort"],
        torque_sensor=data["effort"],
        q_ref=data["position"],
        qd_ref=np.zeros_like(data["position"]),
        foot_force=data["normal_force"],
        contact=data["in_contact"].astype(bool),
        stance=data["stance"].astype(bool),
        phase=data.get("phase", zeros4),
        trunk_pos=data["trunk_position"],
        trunk_quat=data["trunk_orientation"],
        trunk_linvel=data["trunk_linear_velocity"],
        trunk_angvel=data["trunk_angular_velocity"],
        timestep=dt,
        gait=Gait(),
        meta={},
    )
    return rec, bool(data["complete"])


def scene_of(path: Path) -> mujoco.MjModel:
    """The scene a run's MCAP was recorded in: the committed robot on its terrain (metadata)."""
    from quadsim.terrain import Terrain, spec_from_metadata

    spec = spec_from_metadata(mcap_log.read_metadata(path))
    return load_scene(terrain=Terrain(spec) if spec is not None else None)
