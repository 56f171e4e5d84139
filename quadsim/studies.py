"""The controller's acceptance studies (issue #8), the tables of docs/control.md.

Each function simulates the default robot and returns plain rows; ``scripts/control_study.py``
prints them as Markdown.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from quadsim import analysis, locomotion
from quadsim import gait as gait_mod
from quadsim import model as model_mod
from quadsim.params import JOINTS, RobotParams, load_params

HIPS_KNEES = tuple(j for j in JOINTS if not j.endswith("abduction"))


def _run(gait: gait_mod.Gait, duration: float, params: RobotParams, mode: str, **kw) -> dict:
    scene = model_mod.compile_scene(params, actuation=locomotion.ACTUATION[mode])
    rec = locomotion.run_gait(scene, gait, duration, params, mode=mode, **kw)
    return analysis.summary(rec, params.mass.total) | {"record": rec}


def walking_row(name: str, summ: dict) -> dict:
    """What a walking table shows of a run."""
    joints = summ["joints"]
    return {
        "run": name,
        "commanded_mps": summ["commanded_speed_mps"],
        "speed_mps": summ["mean_speed_mps"],
        "roll_deg": summ["max_abs_roll_deg"],
        "pitch_deg": summ["max_abs_pitch_deg"],
        "hip_peak_Nm": max(joints[j]["peak_Nm"] for j in JOINTS if j.endswith("hip")),
        "knee_peak_Nm": max(joints[j]["peak_Nm"] for j in JOINTS if j.endswith("knee")),
        "warnings": len(summ["warnings"]),
    }


def gaits(duration: float = 12.0, params: RobotParams | None = None) -> list[dict]:
    """Every shipped gait but the paper's, and the trot at 0.2-1.0 m/s, under model control."""
    p = params if params is not None else load_params()
    rows = []
    for name in ("trot", "walk", "pace", "bound"):
        rows.append(walking_row(name, _run(gait_mod.load_gait(name), duration, p, "model")))
    for speed in (0.2, 0.8, 1.0):
        g = gait_mod.load_gait("trot").with_overrides(speed=speed)
        rows.append(walking_row(f"trot {speed:g} m/s", _run(g, duration, p, "model")))
    return rows


def gain_sensitivity(
    mode: str, scales: tuple[float, ...] = (0.7, 1.0, 1.3), duration: float = 12.0
) -> tuple[list[dict], dict[str, float]]:
    """The default trot's envelope at each gain scale; worst relative change against 1.0.

    Returns:
      (rows: scale, FR_hip peak, RL_hip p95, RL_knee peak, speed; worst change over the hips
      and knees of p95 and of the peak, as fractions).
    """
    p = load_params()
    g = gait_mod.load_gait("trot")
    env, rows = {}, []
    for k in scales:
        s = _run(g, duration, p, mode, gain_scale=k)
        env[k] = analysis.envelope(s["record"])
        rows.append(
            {
                "gain_scale": k,
                "FR_hip_peak_Nm": env[k]["FR_hip"]["peak_Nm"],
                "RL_hip_p95_Nm": env[k]["RL_hip"]["p95_Nm"],
                "RL_knee_peak_Nm": env[k]["RL_knee"]["peak_Nm"],
                "speed_mps": s["mean_speed_mps"],
            }
        )
    worst = {"p95": 0.0, "peak": 0.0}
    for k in scales:
        for j in HIPS_KNEES:
            for stat, key in (("p95", "p95_Nm"), ("peak", "peak_Nm")):
                change = abs(env[k][j][key] / env[1.0][j][key] - 1.0)
                worst[stat] = max(worst[stat], change)
    return rows, worst


def robustness(duration: float = 10.0) -> tuple[list[dict], list[dict]]:
    """A 15 N s lateral push at 6 s, and 10 kg more payload, on the default trot.

    Returns:
      (the push's rows per time window, the heavier robot's walking row).
    """
    p = load_params()
    g = gait_mod.load_gait("trot")
    pushed = _run(g, duration, p, "model", push=(6.0, np.array([0.0, 15.0, 0.0])))
    rec = pushed["record"]
    roll, _ = analysis.roll_pitch(rec)
    rows = []
    for a, b in ((5.0, 6.0), (6.0, 6.5), (6.5, 7.0), (7.0, 8.0)):
        w = (rec.time >= a) & (rec.time < b)
        x = rec.trunk_pos[w, 0]
        rows.append(
            {
                "run": f"push, {a:g}-{b:g} s",
                "roll_deg": float(np.degrees(np.abs(roll[w]).max())),
                "lateral_speed_mps": float(np.abs(rec.trunk_linvel[w, 1]).max()),
                "speed_mps": float((x[-1] - x[0]) / (b - a)),
            }
        )
    heavy = p.replace(
        mass=dataclasses.replace(p.mass, payload=p.mass.payload + 10.0, total=p.mass.total + 10.0)
    )
    return rows, [walking_row("+10 kg payload", _run(g, duration, heavy, "model"))]
