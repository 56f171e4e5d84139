"""Reproduce the paper's Figs. 6-9 (torque and angle of hip and knee, FR and RL) as PNG files.

Needs the optional plot extra: pip install -e ".[plot]"
    python scripts/plot_results.py            # writes docs/figures/*.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from quadsim.cli import ArgumentParser, run_main
from quadsim.params import JOINTS, REPO_ROOT

FIGURES = (
    ("fig6_fr_hip.png", "FR_hip", "Fig. 6: torque and angle of hip, right front leg"),
    ("fig7_fr_knee.png", "FR_knee", "Fig. 7: torque and angle of knee, right front leg"),
    ("fig8_rl_hip.png", "RL_hip", "Fig. 8: torque and angle of hip, left back leg"),
    ("fig9_rl_knee.png", "RL_knee", "Fig. 9: torque and angle of knee, left back leg"),
)


def plot(
    rec,
    out_dir: Path,
    prefix: str = "",
    t_span: tuple[float, float] | None = None,
    title_note: str = "",
) -> list[Path]:
    """One PNG per paper figure from a record; returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    t = rec.time
    sel = slice(None) if t_span is None else (t >= t_span[0]) & (t <= t_span[1])
    paths = []
    for name, joint, title in FIGURES:
        j = JOINTS.index(joint)
        leg = j // 3
        fig, ax = plt.subplots(figsize=(7, 3.2), dpi=120)
        ax.plot(t[sel], rec.torque[sel, j], color="tab:red", lw=0.9, label="torque")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("torque [N m]", color="tab:red")
        stance = rec.stance[sel, leg]
        ymin, ymax = ax.get_ylim()
        ax.fill_between(
            t[sel], ymin, ymax, where=stance, color="0.9", step="mid", label="support phase"
        )
        ax.set_ylim(ymin, ymax)
        ax2 = ax.twinx()
        ax2.plot(t[sel], np.degrees(rec.q[sel, j]), color="tab:blue", lw=0.9)
        ax2.set_ylabel("angle [deg]", color="tab:blue")
        ax.set_title(title + title_note, fontsize=9)
        fig.tight_layout()
        path = out_dir / f"{prefix}{name}"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, default=REPO_ROOT / "docs" / "figures")

    def job(args: argparse.Namespace) -> int:
        from quadsim import gait, locomotion, model, sim
        from quadsim.params import load_params

        args.out.mkdir(parents=True, exist_ok=True)
        scene = model.load_scene()
        g = gait.load_gait("trot")
        torque_scene = model.load_scene(actuation=locomotion.ACTUATION[g.control.mode])
        rec = locomotion.run_gait(torque_scene, g, 6.0, load_params())
        t0 = g.start_time + (g.ramp_cycles + 1) * g.period
        written = plot(
            rec, args.out, "", (t0, t0 + 2.0), f" (default trot, {g.control.mode} control)"
        )
        gp = gait.load_gait("trot_paper")
        rec_p = sim.run(scene, gp, 3.0)
        t1 = gp.start_time + gp.ramp_cycles * gp.period
        written += plot(
            rec_p, args.out, "paper_", (t1 - 1.0, t1 + 0.7), " (paper's singular touchdown)"
        )
        for p in written:
            print(f"wrote {p}")
        return 0

    return run_main(parser, argv, job)


if __name__ == "__main__":
    sys.exit(main())
