"""Where a study import reads from: a manifest on disk, a zip holding one, or a gaitloop data
package (converted to the manifest it stands for).

A :class:`StudySource` is the manifest's bytes plus a reader for the files it names; the
importer (:mod:`.study_import`) never sees where they came from.
"""

from __future__ import annotations

import csv
import io
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from gaitloop.core.settings import FIXED_SETTINGS, SETTING_KEYS
from gaitloop.formats.signal_files import signal_path
from gaitloop.formats.table_schemas import FORMAT
from gaitloop.formats.tables_csv import read_csv_table
from gaitloop.study.manifest import PHASE_CODES, Problem, StudyImportError

__all__ = ["StudySource", "source_from_path", "source_from_zip"]

_FIXED_KEYS = tuple(s.key for s in FIXED_SETTINGS)


@dataclass(frozen=True)
class StudySource:
    """A manifest and the files it names.

    Attributes:
        name: how messages name the manifest (its file name).
        manifest: the manifest's bytes (UTF-8 CSV, columns of :mod:`.study_manifest`).
        read: a path relative to the manifest → the file's bytes, or None when there is none.
        notes: what the source left out, in words (e.g. a package's closed-loop sessions).
    """

    name: str
    manifest: bytes
    read: Callable[[str], bytes | None]
    notes: tuple[str, ...] = ()


def source_from_path(path: Path) -> StudySource:
    """A manifest file on disk (files relative to its folder) or a zip
    (:func:`source_from_zip`)."""
    if path.suffix.lower() == ".zip":
        return source_from_zip(path.read_bytes(), path.name)
    root = path.resolve().parent

    def read(rel: str) -> bytes | None:
        target = (root / rel).resolve()
        if root not in target.parents or not target.is_file():
            return None
        return target.read_bytes()

    return StudySource(path.name, path.read_bytes(), read)


def source_from_zip(data: bytes, name: str) -> StudySource:
    """A zip holding ``manifest.csv`` (at its top or in one top folder) and the files it names
    relative to it, or a gaitloop data package (``datapackage.json``, exported with signals)."""
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
    except zipfile.BadZipFile:
        raise StudyImportError(name, [Problem("not a zip file")]) from None
    names = set(zf.namelist())
    if "datapackage.json" in names:
        return _package_source(zf, name)
    manifests = [n for n in names if PurePosixPath(n).name == "manifest.csv"
                 and len(PurePosixPath(n).parts) <= 2]
    if len(manifests) != 1:
        raise StudyImportError(name, [Problem(
            "the zip must hold one manifest.csv (at its top or in one top folder) or be a "
            f"gaitloop data package; found {len(manifests)} manifests")])
    base = PurePosixPath(manifests[0]).parent

    def read(rel: str) -> bytes | None:
        member = rel if str(base) == "." else str(base / rel)
        return zf.read(member) if member in names else None

    return StudySource(f"{name}:{manifests[0]}", zf.read(manifests[0]), read)


def _package_source(zf: zipfile.ZipFile, name: str) -> StudySource:
    """The manifest a gaitloop data package stands for: its data-collection conditions with
    their signal files, ratings by person code, subjects with body data and IPG."""
    import json

    meta = json.loads(zf.read("datapackage.json"))
    if (meta.get("gaitloop") or {}).get("format") != FORMAT:
        raise StudyImportError(name, [Problem(
            f"unsupported data package format {(meta.get('gaitloop') or {}).get('format')!r}")])
    tables: dict[str, list[dict[str, Any]]] = {}
    for table in ("subjects", "sessions", "conditions", "ratings"):
        try:
            tables[table] = read_csv_table(table, zf.read(f"{table}.csv").decode("utf-8"))
        except KeyError:
            raise StudyImportError(name, [Problem(f"the package has no {table}.csv")]) from None
        except ValueError as exc:
            raise StudyImportError(name, [Problem(str(exc))]) from None
    subjects = {s["subject"]: s for s in tables["subjects"]}
    kinds = {s["session"]: s["kind"] for s in tables["sessions"]}
    raters = sorted({r["rater"] for r in tables["ratings"]})
    by_condition: dict[int, dict[str, dict[str, int]]] = {}
    for r in tables["ratings"]:
        by_condition.setdefault(r["condition"], {}).setdefault(r["rater"], {})[r["phase"]] = \
            r["rating"]
    header = ["subject", "session", "condition", "label", *SETTING_KEYS, *_FIXED_KEYS,
              "recording", "transient_s", "height_cm", "weight_kg", "age_years", "sex",
              *[f"ipg.{k}" for k in SETTING_KEYS],
              *[f"rating.{p}.{ph}" for p in raters for ph in PHASE_CODES]]
    out = io.StringIO()
    writer = csv.DictWriter(out, header, lineterminator="\n")
    writer.writeheader()
    skipped = 0
    for c in tables["conditions"]:
        if kinds.get(c["session"]) != "data_collection":
            skipped += 1
            continue
        s = subjects.get(c["subject"], {})
        row: dict[str, Any] = {
            "subject": c["subject"], "session": f"package session {c['session']}",
            "condition": c["index"], "label": c["set_group"] or "",
            **{k: c[k] for k in (*SETTING_KEYS, *_FIXED_KEYS) if c[k] is not None},
            "recording": signal_path(c["condition"]), "transient_s": c["skip_s"],
            "height_cm": None if s.get("height_m") is None else round(s["height_m"] * 100, 6),
            "weight_kg": s.get("mass_kg"), "age_years": s.get("age_y"), "sex": s.get("sex"),
            **{f"ipg.{k}": s.get(f"ipg_{k}") for k in SETTING_KEYS},
        }
        for person, phases in by_condition.get(c["condition"], {}).items():
            row.update({f"rating.{person}.{ph}": v for ph, v in phases.items()})
        writer.writerow(row)
    members = set(zf.namelist())
    notes = ((f"{skipped} closed-loop trial conditions of the package are not study data to "
              "import and were left out"),) if skipped else ()
    return StudySource(f"{name}:datapackage.json", out.getvalue().encode("utf-8"),
                       lambda rel: zf.read(rel) if rel in members else None, notes)
