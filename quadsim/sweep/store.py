"""A study's folder: rows streamed as they finish, the spec they belong to, the final tables.

``OUT/spec.json``
    What the rows belong to: the spec, the base robot's and gait's tables and the quadsim
    version (:attr:`quadsim.sweep.variant.Study.inputs`) and their digest. A resume is refused
    when any of them differs.
``OUT/rows.jsonl``
    One JSON row per line, appended and flushed as each variant finishes (completion order).
    A killed sweep loses only the variants in flight; a line torn by the kill is dropped on
    resume.
``OUT/results.json``, ``OUT/results.csv``
    Every row, ordered by id, written atomically (temporary name, then rename) when the study
    is complete. ``results.json`` is what ``scripts/size_drives.py`` reads.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any, TextIO

from quadsim.errors import ConfigError
from quadsim.params import JOINTS

FORMAT = "quadsim-study/1"
"""Version of the folder's layout, in spec.json."""
SPEC_FILE = "spec.json"
ROWS_FILE = "rows.jsonl"
RESULTS_JSON = "results.json"
RESULTS_CSV = "results.csv"
_STALE = (RESULTS_JSON, RESULTS_CSV, "pareto.json", "pareto.csv", "pareto.png", "best.json")
"""Outputs of a previous study that a fresh start removes (they would describe another one)."""


def write_atomic(path: Path, text: str) -> None:
    """Write under a temporary name and rename: a killed sweep leaves no complete-looking file."""
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(text)
    tmp.replace(path)


def dumps_row(row: dict[str, Any]) -> str:
    """A row as one line of JSON (keys sorted: equal rows give equal bytes)."""
    return json.dumps(row, sort_keys=True, separators=(",", ":"))


class RowStore:
    """The rows of one study on disk: what is done, and a line appended per new row."""

    def __init__(
        self,
        out_dir: str | Path,
        kind: str,
        inputs: dict[str, Any],
        digest: str,
        *,
        resume: bool = False,
        overwrite: bool = False,
        reusable: bool = False,
        variants: int | None = None,
    ) -> None:
        """Open (or start) the study in ``out_dir``.

        Args:
          out_dir: The study's folder (made if missing).
          kind: 'sweep' or 'optimize' (a folder holds one kind).
          inputs: What the rows belong to (spec, robot, gait, version).
          digest: Digest of ``inputs``.
          resume: Keep the rows on disk (the spec must match) and run only the missing ids.
          overwrite: Start again even when the folder holds another study's rows.
          reusable: The default folder: may be started again without ``overwrite``.
          variants: Number of variants (ids 0..variants-1), None when open-ended.

        Raises:
          ConfigError: A resume against a different spec, a folder holding another study's
            rows without ``resume`` or ``overwrite``, or an unreadable rows file.
        """
        self.dir = Path(out_dir)
        self.kind, self.inputs, self.digest, self.variants = kind, inputs, digest, variants
        self.rows: dict[int, dict[str, Any]] = {}
        self._file: TextIO | None = None
        self.dir.mkdir(parents=True, exist_ok=True)
        spec_path, rows_path = self.dir / SPEC_FILE, self.dir / ROWS_FILE
        # Only a resume reads the old rows (and checks their ids against this study): an
        # overwrite throws them away, whatever study they were.
        held = rows_path.exists() and any(x.strip() for x in rows_path.read_text().splitlines())
        if resume and spec_path.exists():
            self._check_same(spec_path)
            self.rows = self._read_rows(rows_path) if rows_path.exists() else {}
        elif held and not resume and not (overwrite or reusable):
            count = sum(1 for x in rows_path.read_text().splitlines() if x.strip())
            raise ConfigError(
                f"{self.dir} holds {count} row(s) of a study: --resume runs only the "
                "missing variants of that study, --overwrite starts again"
            )
        elif held and resume:
            raise ConfigError(f"{rows_path}: no {SPEC_FILE} beside it; cannot check the spec")
        if not self.rows:
            for name in _STALE:
                (self.dir / name).unlink(missing_ok=True)
        doc = {"format": FORMAT, "kind": kind, "digest": digest, "variants": variants}
        write_atomic(spec_path, json.dumps({**doc, "inputs": inputs}, indent=2, sort_keys=True))
        # Rewrite the good rows (a torn last line must not prefix the next row), then append.
        write_atomic(rows_path, "".join(dumps_row(r) + "\n" for r in self.rows.values()))
        self._file = rows_path.open("a")

    def _check_same(self, spec_path: Path) -> None:
        try:
            doc = json.loads(spec_path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ConfigError(f"{spec_path}: unreadable ({exc}); cannot resume") from None
        if doc.get("format") != FORMAT or doc.get("kind") != self.kind:
            raise ConfigError(
                f"{spec_path}: a {doc.get('kind')!r} study of format {doc.get('format')!r}; "
                f"cannot resume it as a {self.kind!r} study of format {FORMAT!r}"
            )
        theirs = doc.get("inputs", {})
        diff = [k for k in self.inputs if theirs.get(k) != self.inputs[k]]
        if diff:
            detail = ""
            if "spec" in diff:
                a, b = theirs.get("spec") or {}, self.inputs["spec"]
                fields = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
                detail = f" (spec fields: {', '.join(fields)})"
            raise ConfigError(
                f"{spec_path}: the study on disk differs in {', '.join(diff)}{detail}; "
                "--resume needs the same spec, robot parameters, gait and quadsim version "
                "(or --overwrite to start again)"
            )

    def _read_rows(self, path: Path) -> dict[int, dict[str, Any]]:
        try:
            lines = path.read_text().splitlines()
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
        rows: dict[int, dict[str, Any]] = {}
        for n, line in enumerate(lines, 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                if n == len(lines):  # the line a killed sweep was writing
                    continue
                raise ConfigError(f"{path}: line {n} is not JSON; the file is damaged") from None
            rid = row.get("id") if isinstance(row, dict) else None
            if not (isinstance(rid, int) and rid >= 0):
                raise ConfigError(f"{path}: line {n}: id {rid!r} is not an integer >= 0")
            if self.variants is not None and rid >= self.variants:
                raise ConfigError(
                    f"{path}: line {n}: id {rid} is beyond this study's {self.variants} "
                    f"variants; valid ids [0, {self.variants})"
                )
            rows[rid] = row
        return rows

    def append(self, row: dict[str, Any]) -> None:
        """Record a finished row: one line, flushed (it survives a kill of this process)."""
        self.rows[row["id"]] = row
        assert self._file is not None
        self._file.write(dumps_row(row) + "\n")
        self._file.flush()

    def ordered(self) -> list[dict[str, Any]]:
        """Every row so far, by id."""
        return [self.rows[k] for k in sorted(self.rows)]

    def close(self) -> None:
        """Close the rows file."""
        if self._file is not None:
            self._file.close()
            self._file = None


def write_results(
    rows: list[dict[str, Any]], out_dir: str | Path, axes: list[str] | None = None
) -> tuple[Path, Path]:
    """``results.json`` (the list of rows, readable by size_drives.py) and ``results.csv``.

    Args:
      rows: The rows, by id.
      out_dir: Folder (made if missing).
      axes: Axis names in the order of the CSV's columns (default: every name, sorted).

    Returns:
      (results.json, results.csv).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jpath = out_dir / RESULTS_JSON
    write_atomic(jpath, json.dumps(rows, indent=2, sort_keys=True) + "\n")
    names = axes if axes is not None else sorted({k for r in rows for k in r["values"]})
    stats = ("peak_Nm", "p95_Nm", "rms_Nm")
    figures = ("mean_speed_mps", "commanded_speed_mps", "max_abs_roll_deg", "max_abs_pitch_deg")
    header = [
        "id",
        *names,
        "status",
        "error",
        "walks",
        "warnings",
        *figures,
    ] + [f"{j}.{s}" for j in JOINTS for s in stats]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        ok = r["status"] == "ok"
        w.writerow(
            [r["id"], *[r["values"].get(a, "") for a in names], r["status"], r["error"]]
            + [r.get("walks", ""), "; ".join(r.get("warnings", []))]
            + [r.get(k, "") for k in figures]
            + [r["joints"][j][s] if ok else "" for j in JOINTS for s in stats]
        )
    cpath = out_dir / RESULTS_CSV
    write_atomic(cpath, buf.getvalue())
    return jpath, cpath
