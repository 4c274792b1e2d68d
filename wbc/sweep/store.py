"""The study's table, ``results.csv``: one row per finished variant, appended as it finishes.

Each row is flushed and synced to disk as soon as its variant is done, so an interrupted study
(Ctrl-C, SIGTERM, a killed machine) keeps every finished variant, and the next run of the same
study on the same folder runs only the others. A line cut short by a kill is dropped on reading.
When the study is complete the file is rewritten in variant order (atomically), which makes the
table of a study the same whichever engine, worker count or interruptions produced it.

CSV, not Parquet: it is appended one line at a time (what resuming needs), read by every tool,
and needs no new dependency.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from wbc.errors import ConfigError

RESULTS = "results.csv"
#: What a study folder may hold (anything else and the folder is refused).
STUDY_FILES = (RESULTS, "study.json", "success_map.png", "settling.png")
#: Columns that describe how a row was computed, not its result (differ between runs).
RUN_FACTS = ("wall_time_s", "worker")


def format_cell(v: Any) -> str:
    """A cell as CSV text: '' for None, exact ``repr`` for floats ('inf' for never)."""
    if v is None:
        return ""
    if isinstance(v, float):
        return "inf" if v == math.inf else ("-inf" if v == -math.inf else repr(v))
    return str(v)


def parse_cell(text: str) -> Any:
    """The value of a CSV cell: None, bool, int, float or text."""
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def check_folder(out: Path) -> None:
    """Refuse an output folder that is a file or holds files a study does not write."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out} exists and is not a folder", field="--out")
    if out.is_dir():
        foreign = sorted(p.name for p in out.iterdir() if p.name not in STUDY_FILES)
        foreign = [n for n in foreign if not (n.startswith(".") and n.endswith(".tmp"))]
        if foreign:
            shown = ", ".join(foreign[:5]) + (", …" if len(foreign) > 5 else "")
            raise ConfigError(
                f"{out} holds files that are not a study's ({shown}): give a new or empty "
                "folder, or the folder of this study to resume it",
                field="--out",
            )


class ResultStore:
    """``results.csv`` of a study folder: what is done, and the rows still to come.

    Args:
        out: the study folder (made if missing).
        columns: the table's columns, in order.
        keys: variant key → index of every variant of the study.

    Raises:
        ConfigError: the folder holds another study's table (other columns or variants).

    """

    def __init__(self, out: Path, columns: Sequence[str], keys: Mapping[str, int]) -> None:
        self.out = Path(out)
        self.path = self.out / RESULTS
        self.columns = list(columns)
        self.keys = dict(keys)
        self.rows: dict[str, dict[str, Any]] = {}
        check_folder(self.out)
        self.out.mkdir(parents=True, exist_ok=True)
        if self.path.exists():
            self._load()
        self._fh: io.TextIOWrapper | None = None

    def _load(self) -> None:
        text = self.path.read_text(encoding="utf-8")
        if text and not text.endswith("\n"):  # the last line was cut short by a kill
            text = text[: text.rfind("\n") + 1]
        reader = csv.reader(io.StringIO(text))
        header = next(reader, None)
        if header is None:
            return
        if header != self.columns:
            raise ConfigError(
                f"{self.path} is the table of another study (its columns differ): give a new "
                "--out, or delete it to start over",
                field="--out",
            )
        stale = 0
        for cells in reader:
            if len(cells) != len(header):
                continue
            row = {c: parse_cell(v) for c, v in zip(header, cells, strict=True)}
            key = str(row["key"])
            if key not in self.keys:
                stale += 1
                continue
            self.rows[key] = row
        if stale:
            raise ConfigError(
                f"{self.path} holds {stale} row(s) of variants that are not in this study (the "
                "study or its scenario changed since): give a new --out, or delete the file to "
                "start over",
                field="--out",
            )
        self._rewrite(sorted(self.rows.values(), key=lambda r: r["index"]))

    def done(self, key: str) -> bool:
        """Whether the variant of ``key`` has its row."""
        return key in self.rows

    def add(self, row: Mapping[str, Any]) -> None:
        """Append one finished variant's row and sync it to disk."""
        full = {c: row.get(c) for c in self.columns}
        if self._fh is None:
            new = not self.path.exists() or self.path.stat().st_size == 0
            self._fh = self.path.open("a", encoding="utf-8", newline="")
            if new:
                csv.writer(self._fh, lineterminator="\n").writerow(self.columns)
        csv.writer(self._fh, lineterminator="\n").writerow(
            [format_cell(full[c]) for c in self.columns]
        )
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.rows[str(full["key"])] = full

    def close(self) -> None:
        """Close the file (rows already synced)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def finish(self) -> list[dict[str, Any]]:
        """Close and rewrite the table in variant order; returns the rows in that order."""
        self.close()
        rows = sorted(self.rows.values(), key=lambda r: r["index"])
        self._rewrite(rows)
        return rows

    def _rewrite(self, rows: Iterable[Mapping[str, Any]]) -> None:
        tmp = self.path.with_name(f".{RESULTS}.{os.getpid()}.tmp")
        with tmp.open("w", encoding="utf-8", newline="") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(self.columns)
            for row in rows:
                w.writerow([format_cell(row.get(c)) for c in self.columns])
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.path)


def read_table(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a ``results.csv`` (cells parsed: None, bool, int, float or text)."""
    with Path(path).open(encoding="utf-8", newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, [])
        return [
            {c: parse_cell(v) for c, v in zip(header, cells, strict=True)}
            for cells in reader
            if len(cells) == len(header)
        ]
