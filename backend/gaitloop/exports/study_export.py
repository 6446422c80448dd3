"""Study exports: a Frictionless Data Package (zip) of tidy CSV tables, per-condition signal
files, and the same tables as JSON.

The tables extend the tidy study format of :mod:`gaitloop.formats.tidy` (the simulated study's
format): ``subjects.csv``, ``conditions.csv``, ``features.csv`` and ``ratings.csv`` start with
exactly its columns, so :func:`gaitloop.formats.tidy.read_tidy` reads an unpacked export, and
add columns (and tables) that the database holds. Every table has a Table Schema in
``datapackage.json`` built from :data:`TABLES` — names, types, units, descriptions, code lists
(``constraints.enum``) and keys.

Identifiers are pseudonymous: subjects by their code, people by ``P01…`` codes
(:func:`gaitloop.exports.study_tables.person_codes`), sessions, conditions and trials by export-local
numbers 1, 2, … in database order (so an export does not reveal database ids, and importing it
into an empty database and exporting again gives identical files), model versions by their
version number. Usernames, display names, password hashes and audit entries are never exported.

The export is split by concept; this module is its public face and re-exports every public name:

* :mod:`.export_schema` — the tables' Table Schemas (:data:`TABLES`, :data:`TABLE_ORDER`);
* :mod:`.export_tables` — the table builders (:func:`collect` → :class:`ExportTables`);
* :mod:`.export_csv` — the CSV form of a table, both ways;
* :mod:`.export_signals` — the per-condition signal files, both ways;
* :mod:`.export_package` — the zip with its ``datapackage.json``, and the JSON form;
* :mod:`.export_jobs` and :mod:`.export_store` — the export as a job, stored for download.
"""

from __future__ import annotations

from gaitloop.exports.package_files import (
    datapackage,
    signal_recordings,
    to_json,
    to_zip_bytes,
    write_zip,
)
from gaitloop.exports.table_rows import ExportTables, collect, map_raters
from gaitloop.formats.signal_files import signal_csv
from gaitloop.formats.table_schemas import (
    FIXED_KEYS,
    FORMAT,
    PHASE_CODES,
    RESPONSES,
    SETTING_UNITS,
    TABLE_ORDER,
    TABLES,
    F,
    columns,
)
from gaitloop.formats.tables_csv import csv_text, read_csv_table

__all__ = [
    "FIXED_KEYS",
    "FORMAT",
    "PHASE_CODES",
    "RESPONSES",
    "SETTING_UNITS",
    "TABLES",
    "TABLE_ORDER",
    "ExportTables",
    "F",
    "collect",
    "columns",
    "csv_text",
    "datapackage",
    "map_raters",
    "read_csv_table",
    "signal_csv",
    "signal_recordings",
    "to_json",
    "to_zip_bytes",
    "write_zip",
]
