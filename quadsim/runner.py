"""The main job: simulate a run and write ``<name>.mcap``, ``<name>.rrd`` and ``summary.json``.

The run is one value (:class:`quadsim.run.RunSpec`), checked whole by
:func:`quadsim.run.prepare` before the first step and before the output folder is touched.
Output files appear under their final names only when the run succeeded; a run that fails
keeps what it recorded as ``<name>.INCOMPLETE.mcap`` and ``<name>.INCOMPLETE.rrd``, and a
killed one leaves ``<name>.mcap.partial`` that ``scripts/replay.py`` can still read.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco

from quadsim import analysis, contact, log_process, mcap_log, sim
from quadsim import urdf as urdf_mod
from quadsim.errors import ConfigError
from quadsim.params import MODELS_DIR, RobotParams
from quadsim.progress import Progress
from quadsim.robot.frames import link_frames
from quadsim.robot_description import robot_description
from quadsim.run import Prepared, RunSpec, prepare, simulate

if TYPE_CHECKING:
    from quadsim import rerun_log

OUR_FILES = (
    "summary.json",
    "{name}.mcap",
    "{name}.rrd",
    "{name}.mcap.partial",
    "{name}.INCOMPLETE.mcap",
    "{name}.INCOMPLETE.rrd",
    "{name}.rrd.partial",
    "summary.json.partial",
    "{name}.replay.rrd",  # replay.py's recording rebuilt from this run's MCAP
    "drives.json",  # written by size_drives.py from this run: stale once the run is replaced
    "drives.csv",
    # plot_results.py's figures of this run
    "fig6_fr_hip.png",
    "fig7_fr_knee.png",
    "fig8_rl_hip.png",
    "fig9_rl_knee.png",
)


def our_files(out_dir: Path) -> list[Path]:
    """The files of any run in ``out_dir`` (whatever its gait or mission was called).

    An imported robot's URDF folder (``robot/``, holding ``robot.urdf``) counts as one.
    """
    out = []
    for p in sorted(out_dir.iterdir()):
        stem = p.name.split(".")[0]
        if p.is_file() and stem and any(p.name == f.format(name=stem) for f in OUR_FILES):
            out.append(p)
        elif p.is_dir() and p.name == "robot" and (p / "robot.urdf").is_file():
            out.append(p)
    return out


@dataclass
class RunResult:
    """What a run produced."""

    record: sim.Record
    """The in-memory record."""
    summary: dict
    """The figures written to summary.json."""
    paths: dict[str, Path] = field(default_factory=dict)
    """Files written, by kind ('mcap', 'rrd', 'summary')."""
    wall_s: dict[str, float] = field(default_factory=dict)
    """Wall time per stage [s]."""
    cpu_s: float = 0.0
    """CPU time of this process, every thread, from the first step to the end of the run [s].

    A writer process (``Logs(process=True)``) is not counted. Over the wall time it tells how
    many cores the run kept busy (``quadsim bench``).
    """


def prepare_output(out_dir: Path, name: str, overwrite: bool, reusable: bool) -> None:
    """Make sure ``out_dir`` holds no other run's files, or refuse.

    Args:
      out_dir: Output folder.
      name: Run file stem.
      overwrite: Replace an older run's files.
      reusable: The folder is the documented default (``runs/trot``), which is reused.

    Raises:
      ConfigError: The folder holds another run and neither flag allows replacing it.
    """
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"--out {out_dir} exists and is not a directory")
    old = our_files(out_dir) if out_dir.is_dir() else []
    if old and not (overwrite or reusable):
        raise ConfigError(
            f"--out {out_dir} already holds a run ({', '.join(p.name for p in old)}); "
            "pass --overwrite to replace it or choose another folder"
        )
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {out_dir}: cannot create the folder ({exc.strerror})") from None
    for p in old:  # never leave an older run's file beside a new one
        if p.is_dir():
            shutil.rmtree(p)
        else:
            p.unlink()


def check_params_files(params: RobotParams) -> None:
    """Check what the parameters name outside themselves: materials and mesh files.

    Raises:
      ConfigError: Naming the key (``contact.body_material``, ``meshes.trunk``, ...).
    """
    table = contact.load_materials()
    for key in ("body_material", "ground_material"):
        try:
            table.material(getattr(params.contact, key))
        except ConfigError as exc:
            raise ConfigError(f"contact.{key}: {exc}") from None
    try:
        table.pair(params.contact.body_material, params.contact.ground_material)
    except ConfigError as exc:
        raise ConfigError(f"contact.body_material / contact.ground_material: {exc}") from None
    for link, path in sorted(params.meshes.items()):
        if not Path(path).is_file():
            raise ConfigError(f"meshes.{link} = {path!r}: no such file")


def _json_safe(value: object) -> object:
    """``value`` with non-finite floats as None: JSON has no NaN (e.g. a leg never swung)."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


class _Logs:
    """The run's MCAP and .rrd writers, fed chunk by chunk as the run is simulated.

    ``sim.run`` calls them while MuJoCo steps the next chunks in its own thread
    (``sim.LOOKAHEAD``), so writing costs little wall time beside stepping
    (docs/performance.md). Files are ``<name>.mcap.partial`` and ``<name>.rrd.partial`` until
    :meth:`close`.
    """

    def __init__(
        self,
        out_dir: Path,
        name: str,
        model: mujoco.MjModel,
        *,
        mcap_metadata: dict | None,
        rerun: bool,
        sample_period: float,
        spawn: bool,
        urdf: str = "",
        inputs: dict | None = None,
    ) -> None:
        from quadsim.drives.dcmotor import ModelDrives, has_drives

        self.out_dir, self.name = out_dir, name
        drives = ModelDrives.of(model) if has_drives(model) else None
        self.mcap = (
            mcap_log.McapLog(
                out_dir / f"{name}.mcap",
                mcap_metadata,
                links=link_frames(model),
                urdf=urdf,
                drives=drives,
            )
            if mcap_metadata is not None
            else None
        )
        self.rrd = None
        if rerun:
            from quadsim import rerun_log  # rerun-sdk's import is slow: pay it only when used

            try:
                # Its own recording id: two runs opened together stay two recordings.
                rid = rerun_log.recording_id(inputs or {"name": name}, out_dir)
                self.rrd = rerun_log.RrdLog(
                    out_dir / f"{name}.rrd.partial",
                    model,
                    sample_period=sample_period,
                    spawn=spawn,
                    recording_id=rid,
                    drives=drives,
                )
            except BaseException:
                if self.mcap is not None:  # nothing ran: leave no file behind
                    self.mcap.discard()
                raise
        self.busy = {kind: 0.0 for kind, sink in self._sinks()}
        """Wall time spent in each writer [s], by kind ('mcap', 'rrd')."""

    def _sinks(self) -> list[tuple[str, mcap_log.McapLog | rerun_log.RrdLog]]:
        return [(k, s) for k, s in (("mcap", self.mcap), ("rrd", self.rrd)) if s is not None]

    def write(self, chunk: sim.Record) -> None:
        """Write one chunk to every log."""
        for kind, sink in self._sinks():
            t = time.perf_counter()
            sink.write(chunk)
            self.busy[kind] += time.perf_counter() - t

    def close(self, ok: bool) -> dict[str, Path]:
        """Finish the files under their final names, or as INCOMPLETE when the run failed.

        Every writer is finished first and the files renamed only then, so that no file gets
        its final name when another one could not be finished.

        Returns:
          The files, by kind ('mcap', 'rrd').

        Raises:
          OSError or the writer's error: A writer could not finish a successful run; the
            other files are then marked INCOMPLETE too.
        """
        finished: list[str] = []
        error: BaseException | None = None
        for kind, sink in self._sinks():
            try:
                if isinstance(sink, mcap_log.McapLog):
                    sink.finish()
                else:
                    sink.close()
                finished.append(kind)
            except Exception as exc:
                # A writer that cannot finish (e.g. a full disk) leaves its .partial file,
                # which never looks complete.
                error = error or exc
        complete = ok and error is None
        paths: dict[str, Path] = {}
        if self.mcap is not None and "mcap" in finished:
            paths["mcap"] = self.mcap.rename(complete)
        if self.rrd is not None and "rrd" in finished:
            final = f"{self.name}.rrd" if complete else f"{self.name}.INCOMPLETE.rrd"
            paths["rrd"] = self.rrd.path.replace(self.out_dir / final)
        if ok and error is not None:
            raise error
        return paths


def run(spec: RunSpec, on_chunk: Callable[[sim.Record], None] | None = None) -> RunResult:
    """Prepare, simulate and write a run: ``<name>.mcap``, ``<name>.rrd``, ``summary.json``.

    Everything is checked (:func:`quadsim.run.prepare`) before the output folder is touched;
    files are named after the gait or the mission unless ``spec.output.name`` says otherwise.

    Args:
      spec: The run.
      on_chunk: Called with each simulated chunk (after the logs got it).

    Raises:
      ConfigError / ReachError: Bad input, before anything runs or is written.
      SimulationError: The run failed; partial logs are kept under INCOMPLETE names.
    """
    wall: dict[str, float] = {}
    t0 = time.perf_counter()
    prep = prepare(spec)
    if spec.output.folder is None:
        raise ConfigError("output folder: none given; use quadsim.run.simulate for a run in memory")
    out_dir = Path(spec.output.folder)
    prepare_output(out_dir, prep.name, spec.output.overwrite, spec.output.reusable)
    wall["setup"] = time.perf_counter() - t0
    duration, model, name = prep.duration, prep.model, prep.name
    robot, logs_spec = prep.robot, spec.logs

    paths: dict[str, Path] = {}
    t = time.perf_counter()
    make_logs = functools.partial(
        _Logs,
        out_dir,
        name,
        model,
        mcap_metadata=_mcap_metadata(prep) if logs_spec.mcap else None,
        rerun=logs_spec.rerun,
        sample_period=float(model.opt.timestep) * logs_spec.record_every,
        spawn=logs_spec.spawn,
        urdf=_description(model, robot, out_dir) if logs_spec.mcap else "",
        inputs=_inputs(prep),
    )
    # Both control loops that run here release the GIL while they step (the servo mode's
    # rollout thread, the compiled model loop), so the writers run on a thread beside them;
    # a writer process (quadsim.log_process) measured slower (docs/performance.md).
    process = bool(logs_spec.process)
    if (logs_spec.mcap or logs_spec.rerun) and process and log_process.available():
        logs: _Logs | log_process.LogProcess = log_process.LogProcess(make_logs)
    else:
        logs = make_logs()
    wall["setup"] += time.perf_counter() - t
    bar = Progress(duration, unit="s", desc=f"simulating {name}", enabled=logs_spec.progress)

    def chunk_done(chunk: sim.Record) -> None:
        if len(chunk) == 0:  # record_every longer than a chunk: nothing kept from this one
            return
        logs.write(chunk)
        if on_chunk is not None:
            on_chunk(chunk)
        bar.update(float(chunk.time[-1] + chunk.timestep))

    t_sim, cpu0 = time.perf_counter(), time.process_time()
    try:
        record = simulate(prep, on_chunk=chunk_done)
        wall["simulate"] = time.perf_counter() - t_sim
        t = time.perf_counter()
        # Before any file gets its final name: a run whose summary fails is incomplete.
        summ = summarise(prep, record)
        wall["summary"] = time.perf_counter() - t
    except BaseException:
        bar.close()
        paths.update(logs.close(ok=False))  # every chunk handed over, marked incomplete
        raise
    bar.close()
    t = time.perf_counter()
    paths.update(logs.close(ok=True))
    wall["log_close"] = time.perf_counter() - t
    wall.update({f"{k}_busy": v for k, v in logs.busy.items()})
    t = time.perf_counter()
    summary_path = out_dir / "summary.json"
    tmp = summary_path.with_suffix(".json.partial")
    text = json.dumps(_json_safe(summ), indent=2, sort_keys=True, allow_nan=False)
    tmp.write_text(text + "\n")
    tmp.replace(summary_path)
    paths["summary"] = summary_path
    wall["summary"] += time.perf_counter() - t
    cpu = time.process_time() - cpu0
    return RunResult(record=record, summary=summ, paths=paths, wall_s=wall, cpu_s=cpu)


ROBOT_FOLDER = "robot"
"""An imported robot's URDF and meshes beside its run: ``<out>/robot/robot.urdf`` and
``<out>/robot/meshes/*.stl``, the package ``robot`` of the bag's /robot_description."""


def _description(model: mujoco.MjModel, robot, out_dir: Path) -> str:
    """The bag's /robot_description: the URDF, its meshes named as ``package://`` URIs.

    The Table-1 robot's meshes are the checkout's ``models/meshes`` (package ``models``); an
    imported robot's are written beside the run (:data:`ROBOT_FOLDER`, package ``robot``):
    ``ROS_PACKAGE_PATH=<checkout>`` or ``=<out>`` lets Rerun, RViz and Foxglove find them.
    """
    if robot.kind == "table1":
        return robot_description(urdf_mod.urdf_text(model, robot.params), MODELS_DIR)
    folder = out_dir / ROBOT_FOLDER
    folder.mkdir(parents=True, exist_ok=True)
    text = urdf_mod.imported_urdf(model, robot)
    for rel, data in urdf_mod.mesh_files(model).items():
        path = folder / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    (folder / "robot.urdf").write_text(text)
    return robot_description(text, folder, package=ROBOT_FOLDER)


def summarise(prep: Prepared, record: sim.Record) -> dict:
    """summary.json of a prepared run: the figures, the robot and its drive limits."""
    from quadsim.run import rerun_inputs

    summ = analysis.summary(record, prep.robot.mass, prep.terrain)
    inputs = rerun_inputs(prep.spec)
    if inputs is not None:
        summ["inputs"] = inputs
    if prep.robot.kind != "table1" or prep.robot.name != "paper":
        summ.update(prep.robot.summary())
        # A mesh the import could not read was left out of the model (its other shapes
        # kept): the run is of a robot that differs from its file, so it says so.
        lost = [f for f in prep.robot.fixes if f.startswith("left out")]
        summ["warnings"] = list(summ.get("warnings", [])) + [f"robot import: {f}" for f in lost]
    if prep.drives is not None and len(record):
        from quadsim.drives import electrical

        summ["drives"] = electrical.summary(
            prep.model, record, prep.robot.mass, prep.drives.to_dict()
        )
        summ["warnings"] = list(summ.get("warnings", [])) + electrical.warnings(summ["drives"])
    return summ


def _inputs(prep: Prepared) -> dict:
    """What makes a run's recording id: its inputs (the same for the same run)."""
    spec = prep.spec
    push = None if prep.push is None else (prep.push[0], prep.push[1])
    inputs = {
        "name": prep.name,
        "gait": prep.gait,
        "duration": float(prep.duration),
        "control": prep.mode,
        "gain_scale": float(spec.control.gain_scale),
        "push": push,
        "record_every": spec.logs.record_every,
        "mission": prep.mission,
        "terrain": prep.terrain.spec if prep.terrain is not None else None,
        "params": prep.robot.params,
    }
    if prep.robot.kind != "table1" or prep.robot.name != "paper":
        inputs["robot"] = prep.robot.source
    if prep.drives is not None:
        inputs["drives"] = prep.drives.to_dict()
    return inputs


def _mcap_metadata(prep: Prepared) -> dict:
    """The run's MCAP metadata; a terrain's whole file, so the scene can be rebuilt."""
    meta = {
        "gait": prep.gait.name,
        "duration_s": prep.duration,
        "control_mode": prep.mode,
        "terrain": "flat",
    }
    if prep.terrain is not None:
        meta["terrain"] = prep.terrain.spec.name
        meta.update({f"terrain.{k}": v for k, v in dataclasses.asdict(prep.terrain.spec).items()})
    robot = prep.robot
    if robot.kind != "table1" or robot.name != "paper":
        meta["robot"] = robot.name
        meta["robot.source"] = robot.source
        meta["robot.file"] = robot.robot_file or ""
        meta["robot.base"] = robot.base
        meta.update({f"robot.joint_map.{k}": v for k, v in robot.joint_map.items()})
    return meta


def format_table(summ: dict) -> str:
    """The per-joint torque table printed by run_trot.py.

    Columns: the steady window's peak, p95 and RMS of |tau|, the whole run's peak (start,
    ramps and stops included), the mean |tau| in support and in swing, and the joint tracking
    error (RMS).
    """
    steady = summ.get("steady_window_s")
    where = f"steady {steady[0]:.1f}-{steady[1]:.1f} s" if steady else "no steady window"
    head = (
        f"{'joint':<14}{'peak':>8}{'p95':>8}{'rms':>8}{'run peak':>10}{'support':>9}"
        f"{'swing':>8}{'track':>8}"
    )
    units = (
        f"{'':<14}{'[N m]':>8}{'[N m]':>8}{'[N m]':>8}{'[N m]':>10}{'[N m]':>9}{'[N m]':>8}"
        f"{'[deg]':>8}"
    )
    lines = [f"torque |tau| over the {where}; run peak over the whole run", head, units]
    whole = summ.get("whole_run", {})
    for name, j in summ["joints"].items():
        run_peak = whole.get(name, {}).get("peak_Nm", float("nan"))
        lines.append(
            f"{name:<14}{j['peak_Nm']:8.2f}{j['p95_Nm']:8.2f}{j['rms_Nm']:8.2f}{run_peak:10.2f}"
            f"{j['support_mean_abs_Nm']:9.2f}{j['swing_mean_abs_Nm']:8.2f}"
            f"{j['tracking_rms_deg']:8.3f}"
        )
    lines.append(
        "support / swing: mean |tau| while the leg supports / swings; track: RMS of the "
        "joint angle's error to its reference"
    )
    lines.append(
        f"speed {summ['mean_speed_mps']:.3f} m/s (commanded {summ['commanded_speed_mps']:.3f}), "
        f"distance {summ['distance_m']:.3f} m, max |roll| {summ['max_abs_roll_deg']:.2f} deg, "
        f"max |pitch| {summ['max_abs_pitch_deg']:.2f} deg, "
        f"feet carry {100 * summ['weight_balance']:.1f}% of the weight"
    )
    drives = summ.get("drives")
    if drives:
        lines += _drive_lines(drives)
    return "\n".join(lines)


def _drive_lines(drives: dict) -> list[str]:
    """The drives-in-the-loop lines of the run table (summary.json ``drives``)."""
    lines = [
        "drives in the loop (summary.json drives):",
        f"{'joint':<14}{'drive':<22}{'peak':>8}{'limit':>8}{'rms':>8}{'V margin':>10}"
        f"{'copper':>8}{'T max':>8}",
        f"{'':<14}{'':<22}{'[A]':>8}{'[A]':>8}{'[A]':>8}{'[%]':>10}{'[W]':>8}{'[C]':>8}",
    ]
    for name, e in drives["joints"].items():
        temp = e.get("max_winding_temp_c")
        lines.append(
            f"{name:<14}{str(e['drive'])[:21]:<22}{e['peak_current_a']:8.1f}"
            f"{e['current_limit_a']:8.1f}{e['rms_current_a']:8.2f}"
            f"{100 * e['voltage_margin']:10.0f}{e['mean_copper_loss_w']:8.2f}"
            f"{'-' if temp is None else f'{temp:.1f}':>8}"
        )
    r = drives["robot"]
    cot = r["cost_of_transport"]
    lines.append(
        f"electrical energy {r['electrical_energy_j']:.0f} J (copper {r['copper_loss_j']:.0f} J, "
        f"mechanical work {r['mechanical_work_j']:.0f} J), mean {r['mean_power_w']:.1f} W, "
        f"peak {r['peak_power_w']:.0f} W, cost of transport "
        f"{'-' if cot is None else f'{cot:.2f}'}, energy balance {100 * r['energy_balance']:.2g}%"
    )
    return lines
