"""Replay a saved run offline in the Rerun viewer (from its .rrd, or rebuilt from its MCAP).

Examples: %(prog)s runs/trot                     # native viewer
          %(prog)s runs/trot --web               # browser: prints the URL
          %(prog)s runs/trot --save trot_from_mcap.rrd

A run folder opens its .rrd. --save rebuilds an .rrd from the run's MCAP (an .rrd given as
the path is copied as it is). The MCAP holds no setpoints, so a rebuilt recording shows the
measured angles without q_ref. --web serves the web viewer on 127.0.0.1 until Ctrl-C.

Exit status: 0 done (viewer opened, file written); 1 no viewer could start (no display,
the viewer failed, the web server stopped on an error) or the disk failed; 2 bad input,
nothing written; 130 the --web server was stopped with Ctrl-C (its normal end), 143 by
SIGTERM.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import re
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from quadsim.cli import EXIT_FAILED, EXIT_OK, ArgumentParser, run_main
from quadsim.errors import ConfigError
from quadsim.replay import check_paths, find_recording, is_incomplete, record_from_mcap

MCAP_SUFFIXES = (".mcap", ".INCOMPLETE.mcap", ".mcap.partial")
"""A run folder's MCAP names, finished first (as quadsim.replay.CANDIDATES orders them)."""
VIEWER_GRACE_S = 3.0
"""How long a freshly started native viewer must survive to count as opened [s]: one that
cannot open a window (winit: no X server) exits within ~0.1 s here."""
INTERRUPTED = 130
TERMINATED = 143
"""Exit status after SIGTERM (128 + 15), the server stopped as after Ctrl-C."""


def _ways_out(reason: str) -> str:
    return (
        f"no Rerun viewer can start here: {reason}. Ways out: --web serves the viewer on "
        "127.0.0.1 for a browser (on another machine through an SSH tunnel to its --port), "
        "or --save OUT.rrd writes a recording to open elsewhere with `rerun OUT.rrd`"
    )


def no_display_reason() -> str | None:
    """Why no native window can open here, or None (only Linux needs a display server)."""
    if not sys.platform.startswith("linux"):
        return None
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None
    return "neither DISPLAY nor WAYLAND_DISPLAY is set"


def viewer_command(rrd: Path) -> list[str]:
    """The native viewer on ``rrd`` (a viewer already listening on Rerun's port takes it)."""
    from quadsim import rerun_log

    return [*rerun_log.rerun_command(), str(rrd)]


def open_viewer(rrd: Path) -> str:
    """Start the native viewer on ``rrd`` and check that it stays up.

    Returns:
      A one-line status.

    Raises:
      ViewerError: No display, or the viewer exited with an error at once.
    """
    from quadsim.rerun_log import ViewerError

    reason = no_display_reason()
    if reason is not None:
        raise ViewerError(_ways_out(reason))
    # The viewer's output goes to an unnamed file, not a pipe: a viewer that lives on after
    # this script would block once a pipe nobody reads filled up.
    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(
            viewer_command(rrd), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err
        )
        try:
            code = proc.wait(timeout=VIEWER_GRACE_S)
        except subprocess.TimeoutExpired:
            return f"opened {rrd} in the Rerun viewer (pid {proc.pid})"
        if code == 0:  # `rerun FILE` hands the file to a viewer already running, and exits
            return f"sent {rrd} to the Rerun viewer already running"
        err.seek(0)
        lines = [ln for ln in err.read().decode(errors="replace").splitlines() if ln.strip()]
    last = lines[-1].strip() if lines else "no message"
    last = re.sub(r" at \S+\.rs:\d+:", ":", last)  # the Rust source path says nothing here
    raise ViewerError(_ways_out(f"the viewer exited at once (exit {code}): {last}"))


def find_mcap(folder: Path) -> Path | None:
    """The MCAP file a run folder holds (finished first), or None."""
    for suffix in MCAP_SUFFIXES:
        found = sorted(
            p for p in folder.glob(f"*{suffix}") if p.name.split(".", 1)[1] == suffix[1:]
        )
        if found:
            return found[0]
    return None


def rebuild(src: Path, out: Path) -> str:
    """Write ``out`` (.rrd, with the blueprint) from the MCAP file ``src``; a status line."""
    from quadsim import rerun_log
    from quadsim.replay import scene_of

    rec, complete = record_from_mcap(src)
    note = ""
    if not complete or is_incomplete(src):
        note = (
            f" (INCOMPLETE recording: {len(rec)} samples up to t = {rec.time[-1]:.3f} s "
            "were recovered)"
        )
    # An id of its own: the same MCAP rebuilds into the same recording, and opened beside the
    # run's own .rrd (which has setpoints) the two stay apart.
    digest = hashlib.sha256(src.read_bytes()).hexdigest()
    rid = rerun_log.recording_id({"rebuilt_from": src.name, "mcap_sha256": digest}, src.parent)
    rerun_log.write_rrd(out, rec, scene_of(src), recording_id=rid, setpoints=False)
    return f"rebuilt {out} from {src}{note}; the MCAP holds no setpoints, so q_ref is not shown"


def _source(path: Path, save: Path | None) -> Path:
    """The recording to read: with --save, a run folder's MCAP (to rebuild from) first."""
    if save is not None and path.is_dir():
        mcap = find_mcap(path)
        if mcap is not None:
            return mcap
    return find_recording(path)


def _save(src: Path, save: Path, *, from_folder: bool) -> str:
    if src.suffix == ".rrd":
        save.write_bytes(src.read_bytes())
        why = "the folder holds no MCAP" if from_folder else "give the .mcap to rebuild"
        return f"copied {src} to {save} as it is, not rebuilt ({why})"
    return rebuild(src, save)


def _viewable(src: Path) -> tuple[Path, str]:
    """An .rrd to show for ``src``: itself, or one rebuilt beside an MCAP file."""
    if src.suffix == ".rrd":
        note = " (INCOMPLETE run: the simulation failed)" if is_incomplete(src) else ""
        return src, note
    out = src.parent / (src.name.split(".", 1)[0] + ".replay.rrd")
    return out, "; " + rebuild(src, out)


class _SigtermError(Exception):
    """SIGTERM arrived: stop the server as Ctrl-C does (Python's default would orphan it)."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise _SigtermError


def _wait(proc: subprocess.Popen) -> int:
    """``proc.wait()`` that Ctrl-C and SIGTERM always interrupt.

    A signal sent to the process may land on any of its threads (rerun-sdk starts some); the
    main thread, blocked in ``waitpid``, then does not run Python's handler until the server
    ends. The likely cause of a 30 s hang seen once in the test suite under load. Waiting in
    short slices lets the interpreter run the handler within 0.2 s.
    """
    while True:
        try:
            return proc.wait(timeout=0.2)
        except subprocess.TimeoutExpired:
            continue


def _serve(rrd: Path, note: str, web_port: int, grpc_port: int) -> int:
    """Serve ``rrd`` until Ctrl-C or SIGTERM (or the server's own end); the exit status."""
    from quadsim import rerun_log

    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread (main() called from a worker): Ctrl-C only
        previous = None
    proc = None
    try:
        with tempfile.TemporaryFile() as log:
            proc = rerun_log.start_web_viewer(rrd, web_port=web_port, grpc_port=grpc_port, log=log)
            url = rerun_log.web_viewer_url(web_port, grpc_port)
            print(f"serving {rrd} in the Rerun web viewer{note}", flush=True)
            print(f"open {url}", flush=True)
            print("Ctrl-C stops the server (exit status 130)", flush=True)
            code = _wait(proc)
    except (KeyboardInterrupt, _SigtermError) as exc:
        if proc is not None:  # else start_web_viewer has stopped what it started
            rerun_log.stop(proc)
        print("stopped the web viewer", file=sys.stderr)
        return INTERRUPTED if isinstance(exc, KeyboardInterrupt) else TERMINATED
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    if code == 0:
        print("the Rerun web viewer stopped by itself")
        return EXIT_OK
    print(f"error: the Rerun web viewer stopped by itself (exit {code})", file=sys.stderr)
    return EXIT_FAILED


def main(argv: list[str] | None = None) -> int:
    """Run the command on ``argv`` (default: the process's arguments); the exit code."""
    from quadsim.rerun_log import GRPC_PORT, PORT_RANGE, WEB_VIEWER_PORT, check_port

    parser = ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("path", type=Path, help="run folder, .rrd or .mcap file")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument(
        "--save",
        type=Path,
        metavar="OUT.rrd",
        help="write an .rrd here instead of opening a viewer (rebuilt from the MCAP)",
    )
    mode.add_argument(
        "--web",
        action="store_true",
        help="serve the web viewer on 127.0.0.1 and print its URL; Ctrl-C stops it",
    )
    lo, hi = PORT_RANGE
    parser.add_argument(
        "--port",
        type=int,
        default=None,
        help=f"--web: HTTP port of the viewer page ({lo}-{hi}, default {WEB_VIEWER_PORT})",
    )
    parser.add_argument(
        "--grpc-port",
        type=int,
        default=None,
        help=f"--web: port of its data server ({lo}-{hi}, default {GRPC_PORT}; "
        "not Rerun's 9876, where other `rerun` commands send their data)",
    )

    def job(args: argparse.Namespace) -> int:
        if not args.web:
            for flag, value in (("--port", args.port), ("--grpc-port", args.grpc_port)):
                if value is not None:
                    raise ConfigError(f"{flag} {value}: only with --web")
        web_port = check_port(WEB_VIEWER_PORT if args.port is None else args.port, "--port")
        grpc_port = GRPC_PORT if args.grpc_port is None else args.grpc_port
        grpc_port = check_port(grpc_port, "--grpc-port")
        if args.web and web_port == grpc_port:
            raise ConfigError(f"--port and --grpc-port are both {web_port}; they must differ")
        src = _source(args.path, args.save)
        check_paths(src, args.save)
        if args.save is not None:
            print(_save(src, args.save, from_folder=args.path.is_dir()))
            return EXIT_OK
        if args.web:
            from quadsim.rerun_log import port_in_use

            for port, flag in ((web_port, "--port"), (grpc_port, "--grpc-port")):
                if port_in_use(port):  # before an MCAP is rebuilt for nothing
                    raise ConfigError(f"{flag} {port} is in use on 127.0.0.1; choose another port")
            rrd, note = _viewable(src)
            return _serve(rrd, note, web_port, grpc_port)
        reason = no_display_reason()  # before rebuilding anything that nobody could see
        if reason is not None:
            from quadsim.rerun_log import ViewerError

            raise ViewerError(_ways_out(reason))
        rrd, note = _viewable(src)
        print(open_viewer(rrd) + note)
        return EXIT_OK

    return run_main(parser, argv, job)
