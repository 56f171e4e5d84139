"""Design studies: many variants of the robot, its gait and its controller, run on a backend.

A sweep is a set of axes, each a dotted path into the study's inputs (``leg.thigh_length``,
``mass.payload``, ``gait.period``, ``control.foothold_k``, ``floor.friction``; the first
sweeps' short names are aliases) with a range, combined as a full grid or sampled as a Latin
hypercube (:mod:`~quadsim.sweep.spec`, :mod:`~quadsim.sweep.paths`). Each variant builds its
robot, runs its gait in its control mode and reports its torque envelope and warnings
(:mod:`~quadsim.sweep.variant`); a combination that cannot work is a failed row with the
reason. Variants run in local processes or on a Dask cluster
(:mod:`~quadsim.sweep.backends`); rows are streamed to ``rows.jsonl`` as they finish and a
study resumes where it stopped (:mod:`~quadsim.sweep.store`, :mod:`~quadsim.sweep.engine`).
:mod:`~quadsim.sweep.pareto` sizes each design's drives and finds the Pareto front of drive
mass against torque margin; :mod:`~quadsim.sweep.optimize` searches the same space with
Optuna. docs/sweeps.md is the guide.
"""

from quadsim.sweep.backends import Backend, DaskBackend, LocalBackend, Lost, make_backend
from quadsim.sweep.engine import SweepIncompleteError, run_sweep
from quadsim.sweep.pareto import Design, best, format_pareto, front, size_study, write_pareto
from quadsim.sweep.paths import ALIASES, PREFIXES, ParamPath, resolve
from quadsim.sweep.spec import (
    AXES,
    GAIT_AXES,
    MODEL_AXES,
    Axis,
    SweepOptions,
    SweepSpec,
    axis_paths,
    check_axis,
    check_spec,
    load_spec,
    parse_axis,
    parse_set,
    spec_from_dict,
    spec_to_dict,
    variants,
)
from quadsim.sweep.store import RowStore, write_results
from quadsim.sweep.variant import Study, make_study, run_variant

__all__ = [
    "ALIASES",
    "AXES",
    "GAIT_AXES",
    "MODEL_AXES",
    "PREFIXES",
    "Axis",
    "Backend",
    "DaskBackend",
    "Design",
    "LocalBackend",
    "Lost",
    "ParamPath",
    "RowStore",
    "Study",
    "SweepIncompleteError",
    "SweepOptions",
    "SweepSpec",
    "axis_paths",
    "best",
    "check_axis",
    "check_spec",
    "format_pareto",
    "front",
    "load_spec",
    "make_backend",
    "make_study",
    "parse_axis",
    "parse_set",
    "resolve",
    "run_sweep",
    "run_variant",
    "size_study",
    "spec_from_dict",
    "spec_to_dict",
    "variants",
    "write_pareto",
    "write_results",
]
