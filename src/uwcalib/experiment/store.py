"""An experiment's results on disk: ``results.csv`` (one row per run), ``histories.jsonl`` (the
per-iteration best fitness and cumulative evaluations of each run) and ``manifest.json``.

Each finished run is appended — history first, then its CSV row, each line flushed and synced —
so a run counts as done once its row is in ``results.csv``. A line cut short by an interruption is
ignored on reading. When the grid is complete, both files are rewritten (atomically) in the grid's
canonical order, so the final files do not depend on the order runs finished in.
Floats are written with ``repr`` (round-trip exact), so anything recomputed from the CSV equals
what the run computed.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

from ..core.errors import InputError
from ..core.files import atomic_write
from ..models.paper import PARAM_NAMES
from ..calib.objective import METRICS

def columns(param_names=PARAM_NAMES) -> list[str]:
    """The columns of results.csv for a model with ``param_names``."""
    return (["key", "optimizer", "arm", "budget", "run", "coordinates", "seed", "nit", "nfev", "stop_reason",
             "fitness"] + [f"error_{m}" for m in METRICS] + ["held_out_rms"] + list(param_names) + ["wall_time_s"])


COLUMNS = columns()  # the paper's model, opencv5
_INT_COLUMNS = {"budget", "run", "seed", "nit", "nfev"}
_STR_COLUMNS = {"key", "optimizer", "arm", "coordinates", "stop_reason"}


def _line(row: dict, names=COLUMNS) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow([_cell(row[c]) for c in names])
    return buffer.getvalue()


def _cell(value) -> str:
    return repr(float(value)) if isinstance(value, float) else str(value)


def _parse(record: dict, names=COLUMNS) -> dict:
    out = {}
    for c in names:
        v = record[c]
        out[c] = v if c in _STR_COLUMNS else int(v) if c in _INT_COLUMNS else float(v)
    return out


class ResultStore:
    """The files of one experiment folder."""

    def __init__(self, results_csv: Path, histories_jsonl: Path, param_names=PARAM_NAMES):
        self.results_csv = Path(results_csv)
        self.histories_jsonl = Path(histories_jsonl)
        self.columns = columns(param_names)

    def rows(self) -> dict[str, dict]:
        """Completed runs by key: each a well-formed line whose history is recorded too. Every line
        is read on its own: one cut short by an interruption (or a truncation), even inside a
        quoted field, is skipped and swallows none of the lines after it."""
        if not self.results_csv.is_file():
            return {}
        histories = self.histories()
        rows = {}
        for line in self.results_csv.read_text(errors="replace").splitlines():
            cells = next(csv.reader([line]), [])
            if cells[:1] == ["key"] and cells != self.columns and not self._cut_header(cells):
                return {}  # another table's header (another model's parameters)
            if len(cells) != len(self.columns) or cells == self.columns:
                continue
            try:
                row = _parse(dict(zip(self.columns, cells)), self.columns)
            except (TypeError, ValueError):
                continue
            if row["key"] in histories:
                rows[row["key"]] = row
        return rows

    def _cut_header(self, cells: list[str]) -> bool:
        """``cells`` are this table's header cut short (the first write interrupted)."""
        n = len(cells)
        return n <= len(self.columns) and cells[:-1] == self.columns[:n - 1] and self.columns[n - 1].startswith(cells[-1])

    def histories(self) -> dict[str, dict]:
        if not self.histories_jsonl.is_file():
            return {}
        out = {}
        for line in self.histories_jsonl.read_text().splitlines():
            try:
                record = json.loads(line)
                out[record["key"]] = record
            except (json.JSONDecodeError, KeyError, TypeError):
                continue
        return out

    def append(self, row: dict, history: dict) -> None:
        """Record one finished run (history, then the row that marks it done)."""
        _append_line(self.histories_jsonl, json.dumps(history) + "\n")
        if not self.results_csv.is_file() or self.results_csv.stat().st_size == 0:
            header = io.StringIO()
            csv.writer(header, lineterminator="\n").writerow(self.columns)
            _append_line(self.results_csv, header.getvalue())
        _append_line(self.results_csv, _line(row, self.columns))

    def finalise(self, order: list[str]) -> None:
        """Rewrite both files with exactly the runs of ``order``, in that order."""
        rows, histories = self.rows(), self.histories()
        missing = [k for k in order if k not in rows]
        if missing:  # never after run_grid, which runs what rows() lacks
            raise InputError(f"{self.results_csv}: no complete row of run {missing[0]} ({len(missing)} runs missing)")
        header = io.StringIO()
        csv.writer(header, lineterminator="\n").writerow(self.columns)
        atomic_write(self.results_csv, header.getvalue() + "".join(_line(rows[k], self.columns) for k in order))
        atomic_write(self.histories_jsonl, "".join(json.dumps(histories[k]) + "\n" for k in order))


def _append_line(path: Path, text: str) -> None:
    # a line cut short earlier (no newline at the end) would merge with this one: end it first
    from ..core.safety import append_journal

    needs_newline = path.is_file() and path.stat().st_size > 0 and _last_byte(path) != b"\n"
    append_journal(path, ("\n" if needs_newline else "") + text)  # only to a file uwcalib wrote


def _last_byte(path: Path) -> bytes:
    with path.open("rb") as fh:
        fh.seek(-1, os.SEEK_END)
        return fh.read(1)
