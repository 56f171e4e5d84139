"""Regenerate the generated model files from the parameters.

models/quadruped.xml, models/scene.xml, models/quadruped.urdf and models/meshes/.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from quadsim.cli import ArgumentParser, run_main
from quadsim.errors import ConfigError
from quadsim.model import build, write_model
from quadsim.params import DEFAULT_PARAMS_PATH, MODELS_DIR, load_params
from quadsim.runner import check_params_files


def main(argv: list[str] | None = None) -> int:
    """Run the command on ``argv`` (default: the process's arguments); the exit code."""
    parser = ArgumentParser(description=__doc__)
    parser.add_argument(
        "--params",
        type=Path,
        default=DEFAULT_PARAMS_PATH,
        help="robot parameter file (default: models/quadruped.toml)",
    )
    parser.add_argument(
        "--out", type=Path, default=MODELS_DIR, help="output folder (default: models/)"
    )

    def job(args: argparse.Namespace) -> int:
        # Everything is checked and compiled before the first file is written.
        params = load_params(args.params)
        try:
            check_params_files(params)
            proto = build(params)
            model = proto.spec.compile()
        except ConfigError as exc:
            raise ConfigError(f"{args.params}: {exc}") from None
        except ValueError as exc:  # MuJoCo's compiler
            msg = " ".join(str(exc).split())
            raise ConfigError(f"{args.params}: MuJoCo cannot compile this robot: {msg}") from None
        if args.out.exists() and not args.out.is_dir():
            raise ConfigError(f"--out {args.out} exists and is not a directory")
        try:
            args.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(
                f"--out {args.out}: cannot create the folder ({exc.strerror})"
            ) from None
        for path in write_model(args.out, params):
            print(f"wrote {path}")
        print(
            f"robot: {model.nbody - 1} bodies, {model.njnt - 1} joints, {model.nu} actuators, "
            f"mass {sum(model.body_mass):.3f} kg"
        )
        return 0

    return run_main(parser, argv, job)
