"""Screenshot Rerun's web viewer showing a run's .rrd, in headless Chromium (no display needed).

Example: python scripts/run_trot.py --duration 10 --out /tmp/shot --overwrite --quiet
         python scripts/screenshot_viewer.py /tmp/shot --out docs/figures/viewer.png

Serves the recording with `rerun --web-viewer` on 127.0.0.1 (ports --port and --grpc-port),
opens it in Chromium driven by Playwright with software WebGL (SwiftShader), waits until the
viewer has loaded the data and its picture stops changing, and writes a PNG.

Needs quadsim's optional extra `screenshot` (pip install -e '.[screenshot]', Playwright's
Python package) and a Chromium: Debian's `apt-get install chromium` gives /usr/bin/chromium.
It never downloads a browser (`playwright install` is not needed, nor run).

Exit status: 0 PNG written; 1 Playwright, Chromium or the viewer could not run; 2 bad input.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from quadsim.cli import EXIT_OK, ArgumentParser, run_main
from quadsim.errors import ConfigError, QuadsimError
from quadsim.replay import find_recording

WEB_PORT = 19091
GRPC_PORT = 19877
"""Defaults beside replay.py --web's (19090, 19876), so both can run at once; none is
Rerun's own (9090, 9876)."""
SIZE_RANGE = (320, 7680)
"""Valid viewport widths and heights [px]."""
WAIT_RANGE = (0.0, 600.0)
"""Valid --wait and --timeout [s]."""
CHROMIUM_ARGS = [
    # Software WebGL: no GPU here. The viewer tries WebGPU first, then falls back to WebGL.
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--enable-webgl",
    "--ignore-gpu-blocklist",
    # The page is on loopback: no update checks, sync or other calls out of the machine.
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
POLL_S = 2.0
"""Time between two screenshots compared to tell that the picture has settled [s]."""


def default_chromium() -> str | None:
    """Debian's Chromium, or one on PATH."""
    for name in ("/usr/bin/chromium", "chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


def check_args(args: argparse.Namespace) -> Path:
    """Refuse bad input before anything starts; the .rrd to show.

    Raises:
      ConfigError: Naming the flag and what is valid.
    """
    from quadsim.rerun_log import check_port

    src = find_recording(args.path)
    if src.suffix != ".rrd":
        raise ConfigError(
            f"path {args.path}: holds no .rrd (found {src.name}); rebuild one with "
            "`python scripts/replay.py RUN --save OUT.rrd` and pass it"
        )
    out: Path = args.out
    if out.suffix.lower() != ".png":
        raise ConfigError(f"--out {out}: valid: a file name ending in .png")
    if not out.parent.is_dir():
        raise ConfigError(f"--out {out}: folder {out.parent} does not exist")
    check_port(args.port, "--port")
    check_port(args.grpc_port, "--grpc-port")
    if args.port == args.grpc_port:
        raise ConfigError(f"--port and --grpc-port are both {args.port}; they must differ")
    lo, hi = SIZE_RANGE
    for flag, value in (("--width", args.width), ("--height", args.height)):
        if not lo <= value <= hi:
            raise ConfigError(f"{flag} {value}: valid range {lo}-{hi} px")
    lo_s, hi_s = WAIT_RANGE
    for flag, value in (("--wait", args.wait), ("--timeout", args.timeout)):
        if not (math.isfinite(value) and lo_s <= value <= hi_s):
            raise ConfigError(f"{flag} {value:g}: valid range [{lo_s:g}, {hi_s:g}] s")
    if args.timeout < args.wait + POLL_S:
        raise ConfigError(
            f"--timeout {args.timeout:g}: valid range [--wait + {POLL_S:g}, {hi_s:g}] s "
            f"(--wait is {args.wait:g} s)"
        )
    if args.chromium is None:
        raise ConfigError(
            "no Chromium found (looked for /usr/bin/chromium and chromium on PATH); install "
            "Debian's (apt-get install chromium) or pass --chromium PATH"
        )
    if not Path(args.chromium).is_file():
        raise ConfigError(f"--chromium {args.chromium}: no such file")
    return src


def shoot(url: str, args: argparse.Namespace) -> tuple[bytes, float, bool]:
    """Load ``url`` in headless Chromium; the PNG, seconds waited, and whether it settled.

    The viewer draws on a canvas with nothing in the page to wait on, so: wait ``--wait``
    seconds for the wasm viewer and the data, then take screenshots every POLL_S seconds
    until two in a row are the same (the data has loaded and the picture is still), or
    ``--timeout`` has passed.

    Raises:
      QuadsimError: Playwright is missing or Chromium failed to start.
    """
    try:
        from playwright.sync_api import Error as PlaywrightError
        from playwright.sync_api import sync_playwright
    except ImportError as exc:
        raise QuadsimError(
            "Playwright is not installed: pip install -e '.[screenshot]' (or pip install "
            f"playwright); no browser download is needed ({exc})"
        ) from None
    launch_args = list(CHROMIUM_ARGS)
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        launch_args.append("--no-sandbox")  # Chromium refuses to run as root with it
    t0 = time.monotonic()
    with sync_playwright() as pw:
        try:
            browser = pw.chromium.launch(executable_path=args.chromium, args=launch_args)
        except PlaywrightError as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else "no message"
            raise QuadsimError(f"--chromium {args.chromium} did not start: {first}") from None
        try:
            page = browser.new_page(viewport={"width": args.width, "height": args.height})
            page.goto(url, wait_until="load", timeout=args.timeout * 1000)
            page.wait_for_selector("canvas", timeout=args.timeout * 1000)
            time.sleep(args.wait)
            last = page.screenshot()
            while time.monotonic() - t0 < args.timeout:
                time.sleep(POLL_S)
                shot = page.screenshot()
                if shot == last:
                    return shot, time.monotonic() - t0, True
                last = shot
            return last, time.monotonic() - t0, False
        finally:
            browser.close()


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("path", type=Path, help="run folder or .rrd file")
    parser.add_argument("--out", type=Path, required=True, help="PNG file to write")
    parser.add_argument(
        "--port", type=int, default=WEB_PORT, help=f"viewer page's HTTP port ({WEB_PORT})"
    )
    parser.add_argument(
        "--grpc-port", type=int, default=GRPC_PORT, help=f"its data server's port ({GRPC_PORT})"
    )
    parser.add_argument("--width", type=int, default=1600, help="viewport width [px] (1600)")
    parser.add_argument("--height", type=int, default=1000, help="viewport height [px] (1000)")
    parser.add_argument(
        "--wait",
        type=float,
        default=20.0,
        help="seconds to let the viewer load before comparing screenshots (20)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=120.0,
        help="seconds at most before the last screenshot is written as it is (120)",
    )
    parser.add_argument(
        "--chromium",
        default=default_chromium(),
        help="Chromium executable (default: /usr/bin/chromium, or chromium on PATH)",
    )

    def job(args: argparse.Namespace) -> int:
        from quadsim import rerun_log

        src = check_args(args)
        with tempfile.TemporaryFile() as log:
            server = rerun_log.start_web_viewer(
                src, web_port=args.port, grpc_port=args.grpc_port, log=log
            )
            try:
                png, waited, settled = shoot(
                    rerun_log.web_viewer_url(args.port, args.grpc_port), args
                )
            finally:
                rerun_log.stop(server)
        args.out.write_bytes(png)
        how = "settled" if settled else "still changing at --timeout; written as it was"
        print(f"wrote {args.out} ({args.width}x{args.height} px, {how} after {waited:.0f} s)")
        return EXIT_OK

    return run_main(parser, argv, job)


if __name__ == "__main__":
    sys.exit(main())
