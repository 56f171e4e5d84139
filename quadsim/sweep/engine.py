"""Running a sweep: the missing variants on a backend, each row streamed to disk as it lands."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from quadsim.errors import QuadsimError
from quadsim.progress import Progress
from quadsim.sweep.backends import Backend, Lost, make_backend
from quadsim.sweep.spec import SweepSpec, variants
from quadsim.sweep.store import RowStore, write_results
from quadsim.sweep.variant import make_study, run_variant


class SweepIncompleteError(QuadsimError):
    """Some variants were lost to the infrastructure; the rows that finished are on disk."""

    def __init__(self, message: str, lost: dict[int, str]) -> None:
        super().__init__(message)
        self.lost = lost


def failed_row(index: int, values: dict[str, float], reason: str) -> dict[str, Any]:
    """The row of a variant whose worker died every time it ran it."""
    return {
        "id": index,
        "values": dict(values),
        "status": "failed",
        "error": f"the worker running this variant died: {reason}",
        "error_kind": "WorkerDied",
        "derived": {},
        "warnings": [],
        "walks": False,
    }


def run_sweep(
    sweep: SweepSpec,
    workers: int | None = None,
    progress: bool = True,
    *,
    scheduler: str | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    overwrite: bool = False,
    reusable: bool = False,
    backend: Backend | None = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Run every variant (with ``out`` and ``resume``: every missing one); rows by id.

    Args:
      sweep: The study.
      workers: Local worker processes (default: one per core); not with ``scheduler``.
      progress: Show a progress bar on stderr.
      scheduler: A Dask scheduler address, or ``local:N`` (see :mod:`quadsim.sweep.backends`).
      out: Folder for spec.json, rows.jsonl (a line per finished row) and, once complete,
        results.json and results.csv; None keeps everything in memory.
      resume: Keep the rows in ``out`` (same spec required) and run only the missing ids.
      overwrite: Start again in an ``out`` that holds another study's rows.
      reusable: ``out`` is the default folder: may be started again without ``overwrite``.
      backend: A backend to use instead of making one (the caller closes it).
      on_row: Called with each new row as it lands (after it is on disk).
      on_start: Called with (rows already on disk, variants to run) before the first runs.

    Returns:
      Every row of the study, ordered by id.

    Raises:
      ConfigError: A bad spec, path or option, before anything runs.
      SweepIncompleteError: Variants lost to the infrastructure (a resume runs them).
    """
    todo = variants(sweep)
    study = make_study(sweep)
    store = None
    if out is not None:
        store = RowStore(
            out,
            "sweep",
            study.inputs,
            study.digest,
            resume=resume,
            overwrite=overwrite,
            reusable=reusable,
            variants=len(todo),
        )
    rows: dict[int, dict[str, Any]] = dict(store.rows) if store else {}
    jobs = [(i, (i, v, study)) for i, v in enumerate(todo) if i not in rows]
    lost: dict[int, str] = {}
    if on_start is not None:
        on_start(len(rows), len(jobs))
    bar = Progress(len(todo), unit="variants", desc="sweep", enabled=progress)
    bar.update(len(rows))
    own = backend is None
    be = backend if backend is not None else make_backend(scheduler, workers, len(jobs))
    try:
        for key, outcome in be.map_unordered(run_variant, jobs):
            if isinstance(outcome, Lost):
                if not outcome.suspect:
                    lost[key] = outcome.reason
                    continue
                outcome = failed_row(key, todo[key], outcome.reason)
            rows[key] = outcome
            if store is not None:
                store.append(outcome)
            bar.update(len(rows))
            if on_row is not None:
                on_row(outcome)
    finally:
        bar.close()
        if own:
            be.close()
        if store is not None:
            store.close()
    ordered = [rows[k] for k in sorted(rows)]
    if lost:
        first = next(iter(lost.values()))
        raise SweepIncompleteError(
            f"{len(lost)} of {len(todo)} variants were lost ({first}); "
            + (f"--resume runs them ({len(rows)} rows are in {out})" if out else "run again"),
            lost,
        )
    if out is not None:
        write_results(ordered, out, [a.name for a in sweep.axes])
    return ordered
