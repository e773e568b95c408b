"""Writing a run's results as a table file: CSV, JSON lines or Parquet.

The rows and their columns come from protocol/tables.py; this module only chooses the
file format. Parquet needs pyarrow (the `data` extra), imported only when asked for.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

FORMATS = ("csv", "jsonl", "parquet")


def write_table(
    rows: Sequence[dict[str, Any]], columns: Sequence[str], fmt: str, out: Path | IO[str] | IO[bytes]
) -> None:
    """Write `rows` (dicts; a missing key is an empty cell) with `columns` in that order,
    to a file or an open stream (a text stream for csv and jsonl, a binary one for parquet).

    csv: a header line, empty cells for None, floats written exactly (`repr`).
    jsonl: one JSON object per row with every column (null where missing; NaN and
    infinities, which JSON has not, as null too).
    parquet: one typed column per column (pyarrow infers the types).
    """
    if fmt == "csv":
        with _text(out) as f:
            writer = csv.writer(f, lineterminator="\n")
            writer.writerow(columns)
            for row in rows:
                writer.writerow([row.get(c) for c in columns])
    elif fmt == "jsonl":
        with _text(out) as f:
            for row in rows:
                f.write(json.dumps({c: _json_safe(row.get(c)) for c in columns}, allow_nan=False))
                f.write("\n")
    elif fmt == "parquet":
        from modgait.protocol.client import optional_import

        pa = optional_import("pyarrow")
        pq = optional_import("pyarrow.parquet")
        table = pa.Table.from_pylist([{c: row.get(c) for c in columns} for row in rows])
        if not rows:  # from_pylist of nothing has no columns: keep the header anyway
            table = pa.table({c: pa.array([], type=pa.null()) for c in columns})
        if isinstance(out, Path):
            pq.write_table(table, out)
        else:  # a binary stream (standard output redirected to a file or a pipe)
            sink = pa.BufferOutputStream()
            pq.write_table(table, sink)
            out.write(sink.getvalue().to_pybytes())
            out.flush()
    else:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}, not {fmt!r}")


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


class _text:
    """Open a path for writing, or use an already open stream without closing it."""

    def __init__(self, out: Path | IO[str]) -> None:
        self._out = out
        self._file: IO[str] | None = None

    def __enter__(self) -> IO[str]:
        if isinstance(self._out, Path):
            self._file = self._out.open("w", encoding="utf-8", newline="")
            return self._file
        return self._out

    def __exit__(self, *exc: object) -> None:
        if self._file is not None:
            self._file.close()
