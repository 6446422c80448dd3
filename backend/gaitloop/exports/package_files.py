"""The export as files: the Frictionless Data Package zip and the JSON form.

The zip holds one CSV per table (:mod:`.export_csv`) in :data:`TABLE_ORDER`, optionally the
signal files (:mod:`.export_signals`), and ``datapackage.json`` — a ``tabular-data-package``
descriptor whose resources carry each table's Table Schema from
:data:`~gaitloop.formats.table_schemas.TABLES`, and whose ``gaitloop`` property records the
format, the software version, the filter and the signal files.
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Callable, Mapping, Sequence
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from gaitloop import __version__
from gaitloop.core.signals import CHANNEL_UNITS
from gaitloop.db.models import Recording
from gaitloop.exports.table_rows import ExportTables
from gaitloop.formats import tidy
from gaitloop.formats.signal_files import signal_csv, signal_path
from gaitloop.formats.table_schemas import FORMAT, TABLE_ORDER, TABLES
from gaitloop.formats.tables_csv import csv_text

__all__ = ["datapackage", "signal_recordings", "signal_resource", "to_json", "to_zip_bytes",
           "write_zip"]

#: ``progress(done, total)``: signal files written so far out of those the zip will hold
SignalProgress = Callable[[int, int], None]


_SIGNAL_WORDS = {"time": "time from the start of the recording",
                 "gait_index": "gait index: position in the right leg's stride, 0–100 %",
                 "gait_index_left": "gait index of the left leg, 0–100 %"}


def signal_resource(member: str, channels: Sequence[str]) -> dict[str, Any]:
    """The Table Schema resource of one signal file (``signals/condition-00001.csv``: ``;``
    separated, the header row, a units row — skipped as a comment row —, one row per sample), so
    that a validator checks every value of it too."""
    fields = [{"name": n, "type": "number", "unit": CHANNEL_UNITS.get(n, "1"),
               "description": _SIGNAL_WORDS.get(n) or n.replace("_", " "),
               "constraints": {"required": True}} for n in ["time", *channels]]
    return {"name": member.removesuffix(".csv").replace("/", "-"), "path": member,
            "profile": "tabular-data-resource", "format": "csv", "mediatype": "text/csv",
            "encoding": "utf-8", "dialect": {"delimiter": ";", "commentRows": [2]},
            "description": "The recording of one condition: time (s) from 0, then its channels "
                           "in SI units (angles in rad, torques in N·m, powers in W; the "
                           "settings tables use degrees); row 2 names the units.",
            "schema": {"fields": fields}}


def datapackage(tables: ExportTables, signals: Sequence[str] = (),
                signal_channels: Mapping[str, Sequence[str]] | None = None) -> dict[str, Any]:
    """The ``datapackage.json`` descriptor for ``tables`` and the zip's ``signals`` members
    (``signal_channels``: each member's channels, for its resource)."""
    resources = []
    for name in TABLE_ORDER:
        spec = TABLES[name]
        schema: dict[str, Any] = {"fields": [f.schema() for f in spec["fields"]],
                                  "primaryKey": spec["primaryKey"]}
        if spec.get("foreignKeys"):
            schema["foreignKeys"] = spec["foreignKeys"]
        resources.append({"name": name, "path": f"{name}.csv", "profile": "tabular-data-resource",
                          "format": "csv", "mediatype": "text/csv", "encoding": "utf-8",
                          "description": spec["description"], "schema": schema})
    resources += [signal_resource(m, (signal_channels or {}).get(m, ())) for m in signals]
    return {
        "profile": "tabular-data-package",
        "name": "gaitloop-study",
        "title": "gaitloop study export",
        "description": "Subjects, sessions, conditions with settings, per-phase features, "
                       "ratings, models, trials and trial steps of a gaitloop study. "
                       "Pseudonymous codes only. Signal files (signals/*.csv, semicolon-"
                       "separated, a units row under the header) are resources too and are "
                       "listed under gaitloop.signals.",
        "version": FORMAT,
        "created": datetime.now(UTC).replace(microsecond=0).isoformat(),
        "licenses": [{"name": "other-closed", "title": "Study data: terms set by the study"}],
        "resources": resources,
        "gaitloop": {"format": FORMAT, "software": f"gaitloop {__version__}",
                     "filter": tables.filter, "signals": list(signals),
                     "tidy_format": tidy.FORMAT_VERSION},
    }


def to_json(tables: ExportTables) -> str:
    """All tables as one JSON document (format, filter, rows per table)."""
    return json.dumps({"format": FORMAT, "filter": tables.filter,
                       "tables": {n: tables.rows[n] for n in TABLE_ORDER}},
                      sort_keys=True, ensure_ascii=False, indent=1)


def to_zip_bytes(db: Session, tables: ExportTables, signals: bool = False) -> bytes:
    """The data package zip in memory (see :func:`write_zip`)."""
    buf = io.BytesIO()
    write_zip(db, tables, buf, signals=signals)
    return buf.getvalue()


def signal_recordings(db: Session, tables: ExportTables) -> list[tuple[int, int, int]]:
    """(export condition number, recording id, samples) of every recording that holds samples,
    in condition order — the signal files a zip with signals contains."""
    ids = list(tables.recordings.values())
    sizes = dict(db.execute(select(Recording.id, Recording.n_samples).where(
        Recording.id.in_(ids), Recording.n_samples > 0)).all()) if ids else {}
    return [(c, r, sizes[r]) for c, r in sorted(tables.recordings.items()) if r in sizes]


def write_zip(db: Session, tables: ExportTables, target: Any, signals: bool = False,
              progress: SignalProgress | None = None) -> list[str]:
    """Write the data package zip to a path or binary file object (with ``signals``: a signal
    file per condition whose recording holds samples, read from ``db`` one at a time, each
    recording's data released once written; ``progress`` is called after each). Returns the
    signal files' member names."""
    sig_names: list[str] = []
    channels: dict[str, list[str]] = {}
    with zipfile.ZipFile(target, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        if signals:
            todo = signal_recordings(db, tables)
            for done, (cond, rec_id, _) in enumerate(todo, start=1):
                row = db.get(Recording, rec_id)
                if row is None:  # deleted since the tables were read
                    continue
                name = signal_path(cond)
                zf.writestr(name, signal_csv(row), compresslevel=1)  # fast; text compresses well
                db.expire(row, ["data"])  # keep one recording's samples in memory, not all
                sig_names.append(name)
                channels[name] = list(row.channels)
                if progress is not None:
                    progress(done, len(todo))
        for name in TABLE_ORDER:
            zf.writestr(f"{name}.csv", csv_text(name, tables.rows[name]))
        zf.writestr("datapackage.json", json.dumps(datapackage(tables, sig_names, channels),
                                                   indent=2, ensure_ascii=False))
    return sig_names
