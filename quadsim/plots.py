"""The paper's Figs. 6-9 (torque and angle of hip and knee, FR and RL) as PNG files.

Needs the optional plot extra (``pip install -e ".[plot]"``); matplotlib is imported only here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quadsim.params import JOINTS

FIGURES = (
    ("fig6_fr_hip.png", "FR_hip", "Fig. 6: torque and angle of hip, right front leg"),
    ("fig7_fr_knee.png", "FR_knee", "Fig. 7: torque and angle of knee, right front leg"),
    ("fig8_rl_hip.png", "RL_hip", "Fig. 8: torque and angle of hip, left back leg"),
    ("fig9_rl_knee.png", "RL_knee", "Fig. 9: torque and angle of knee, left back leg"),
)
"""(file name, joint, title) of each figure."""


def plot(
    time: np.ndarray,
    torque: np.ndarray,
    q: np.ndarray,
    stance: np.ndarray,
    out_dir: Path,
    prefix: str = "",
    t_span: tuple[float, float] | None = None,
    title_note: str = "",
) -> list[Path]:
    """One PNG per paper figure; returns the paths.

    Args:
      time: Sample times, shape (N,) [s].
      torque: Joint torques, shape (N, 12), ``JOINTS`` order [N m].
      q: Joint angles, shape (N, 12) [rad] (plotted in degrees).
      stance: Support phase per leg, shape (N, 4) bool (shaded).
      out_dir: Folder of the PNGs (created).
      prefix: Prefix of the file names.
      t_span: Time window [s] (default: everything).
      title_note: Appended to each title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t = np.asarray(time)
    sel = slice(None) if t_span is None else (t >= t_span[0]) & (t <= t_span[1])
    paths = []
    for name, joint, title in FIGURES:
        j = JOINTS.index(joint)
        leg = j // 3
        fig, ax = plt.subplots(figsize=(7, 3.2), dpi=120)
        ax.plot(t[sel], torque[sel, j], color="tab:red", lw=0.9, label="torque")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("torque [N m]", color="tab:red")
        ymin, ymax = ax.get_ylim()
        ax.fill_between(
            t[sel], ymin, ymax, where=stance[sel, leg], color="0.9", step="mid",
            label="support phase",
        )  # fmt: skip
        ax.set_ylim(ymin, ymax)
        ax2 = ax.twinx()
        ax2.plot(t[sel], np.degrees(q[sel, j]), color="tab:blue", lw=0.9)
        ax2.set_ylabel("angle [deg]", color="tab:blue")
        ax.set_title(title + title_note, fontsize=9)
        fig.tight_layout()
        path = out_dir / f"{prefix}{name}"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths
