"""The CSV form of the export's tables, both ways.

Cells by Table Schema type: empty = missing; ``object``/``array`` as compact JSON (sorted keys);
``boolean`` as ``true``/``false``; ``number`` as Python's shortest round-trip ``repr`` of the
float; ``integer`` in decimal. Columns and types come from
:data:`~gaitloop.formats.table_schemas.TABLES`, so :func:`read_csv_table` inverts
:func:`csv_text` exactly.

Text cells (``string`` and ``datetime``) that a spreadsheet would run as a formula — starting
with ``=``, ``+``, ``-``, ``@``, a tab or a carriage return (OWASP, "CSV Injection") — are
written with a leading apostrophe: ``=1+1`` as ``'=1+1``. Text that is a plain number
(``-5``, ``+1.5e3``) is not a formula and is left alone, and so are number, integer, boolean and
JSON columns. To keep the mapping invertible, text that already starts with apostrophes before
such a character gets one more (``'=x`` → ``''=x``); the reader removes exactly one apostrophe
from any text cell of the form ``'…'<trigger>…``, so an export imports back unchanged.
"""

from __future__ import annotations

import csv
import io
import json
import re
from collections.abc import Iterable
from typing import Any

from gaitloop.formats.table_schemas import TABLES

__all__ = ["csv_text", "neutralise", "read_csv_table", "restore"]

#: text a spreadsheet would evaluate: optional apostrophes (ours, or the text's), then a trigger
_FORMULA = re.compile(r"'*[=+\-@\t\r]")
_ESCAPED = re.compile(r"'+[=+\-@\t\r]")
_PLAIN_NUMBER = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?")


def neutralise(text: str) -> str:
    """``text`` safe to open in a spreadsheet: an apostrophe before a formula-like start."""
    if _FORMULA.match(text) and not _PLAIN_NUMBER.fullmatch(text):
        return "'" + text
    return text


def restore(cell: str) -> str:
    """The text :func:`neutralise` was given (its inverse on every text it can return)."""
    return cell[1:] if _ESCAPED.match(cell) else cell


def _cell(v: Any, ftype: str) -> str:
    if v is None:
        return ""
    if ftype in ("object", "array"):
        return json.dumps(v, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    if ftype == "boolean":
        return "true" if v else "false"
    if ftype == "number":
        return repr(float(v))
    if ftype == "integer":
        return str(int(v))
    return neutralise(str(v))


def csv_text(table: str, rows: Iterable[dict[str, Any]]) -> str:
    """``table``'s rows as CSV text: a header of its columns, one line per row."""
    fields = TABLES[table]["fields"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([f.name for f in fields])
    for r in rows:
        w.writerow([_cell(r.get(f.name), f.type) for f in fields])
    return buf.getvalue()


def _parse(v: str, ftype: str) -> Any:
    if v == "":
        return None
    if ftype in ("object", "array"):
        return json.loads(v)
    if ftype == "boolean":
        return v in ("true", "True", "TRUE", "1")
    if ftype == "number":
        return float(v)
    if ftype == "integer":
        return int(v)
    return restore(v)


def read_csv_table(table: str, text: str) -> list[dict[str, Any]]:
    """Typed rows of one exported table (the inverse of :func:`csv_text`)."""
    types = {f.name: f.type for f in TABLES[table]["fields"]}
    if len(text) > csv.field_size_limit():  # a model's parameters exceed the 128 KiB default
        csv.field_size_limit(len(text))
    rd = csv.DictReader(io.StringIO(text))
    missing = [c for c in types if c not in (rd.fieldnames or [])]
    if missing:
        raise ValueError(f"{table}.csv: missing column(s) {', '.join(missing)}")
    return [{k: _parse(r[k], t) for k, t in types.items()} for r in rd]
