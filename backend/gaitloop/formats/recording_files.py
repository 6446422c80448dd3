"""Uploaded recording files → :class:`gaitloop.core.signals.Recording`, with precise errors.

Two formats (docs/data-formats.md):

* **CSV**: comma- or semicolon-separated (detected from the header row); a header row of channel
  names, optionally with units in brackets (``hip_angle_left [rad]``); an optional units row
  right below the header; an optional ``time`` column (s). With ``;`` as delimiter a decimal
  comma is accepted. Lines starting with ``#`` are comments. The sample rate comes from the
  ``sample_rate`` parameter or, without it, from the time column.
* **JSON**: ``{"sample_rate": 200, "channels": {"gait_index": [...], ...}, "units": {...}?}``.

Column names are resolved to gaitloop channels in this order: the upload's channel map
(``{file column: channel}``; an empty target ignores the column), the canonical name, then the
built-in aliases (:data:`ALIASES`: ``time_s``, ``t``, ``left_hip_angle``, ``hip_angle_l_deg``,
…). Declared units that are known multiples of the SI unit (degrees, N·mm, kN·m, mW, kW, ms) are
converted (:data:`UNIT_FACTORS`); the result always holds the canonical channels in SI units.

Every failure is an :class:`UploadError` whose message starts with the file name (when given),
then the row (file line, 1-based, or the JSON sample) and the column (or the JSON channel), then
the rule broken. Nothing here touches the database.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gaitloop.core.signals import (
    CHANNEL_UNITS,
    JOINTS,
    SIDES,
    Recording,
    RecordingError,
    channel_name,
)
from gaitloop.errors import DomainError, code_of_status

__all__ = [
    "ALIASES",
    "UNIT_FACTORS",
    "ParsedUpload",
    "UploadError",
    "check_channel_map",
    "located_error",
    "parse_csv",
    "parse_json",
    "parse_upload",
    "resolve_column",
    "unit_factor",
    "unit_ok",
    "with_file_name",
]

_HEADER_UNIT = re.compile(r"^\s*([^\[\(]+?)\s*(?:[\[\(]\s*([^\]\)]*?)\s*[\]\)])?\s*$")
_KNOWN = ", ".join(sorted(CHANNEL_UNITS))

UNIT_FACTORS: dict[str, dict[str, float]] = {
    "rad": {"rad": 1.0, "radian": 1.0, "radians": 1.0,
            "deg": math.pi / 180, "degree": math.pi / 180, "degrees": math.pi / 180,
            "°": math.pi / 180},
    "N·m": {"nm": 1.0, "newtonmetre": 1.0, "newtonmeter": 1.0,
            "nmm": 1e-3, "newtonmillimetre": 1e-3, "newtonmillimeter": 1e-3,
            "knm": 1e3, "kilonewtonmetre": 1e3, "kilonewtonmeter": 1e3},
    "W": {"w": 1.0, "watt": 1.0, "watts": 1.0, "mw": 1e-3, "milliwatt": 1e-3,
          "milliwatts": 1e-3, "kw": 1e3, "kilowatt": 1e3, "kilowatts": 1e3},
    "%": {"%": 1.0, "percent": 1.0, "pct": 1.0},
    "s": {"s": 1.0, "sec": 1.0, "second": 1.0, "seconds": 1.0,
          "ms": 1e-3, "msec": 1e-3, "millisecond": 1e-3, "milliseconds": 1e-3},
}
"""SI unit → {normalised spelling: factor to SI}. Spellings are lower case without spaces, dots,
``·``, ``⋅``, ``*`` or ``-`` (so ``N·mm``, ``N mm``, ``Nmm`` and ``N*mm`` are all ``nmm``)."""


def _alias_table() -> dict[str, tuple[str, str]]:
    """alias → (channel, implied unit or ''), for unambiguous spellings only."""
    table: dict[str, tuple[str, str]] = {}
    for alias in ("t", "time_s", "time_sec", "t_s", "time_seconds"):
        table[alias] = ("time", "")
    for alias in ("time_ms", "t_ms", "time_msec"):
        table[alias] = ("time", "ms")
    for alias in ("gi", "gait_index_right", "gait_index_r", "gi_right", "gi_r"):
        table[alias] = ("gait_index", "")
    for alias in ("gi_left", "gi_l", "gait_index_l"):
        table[alias] = ("gait_index_left", "")
    sides = {"left": ("left", "l", "lt"), "right": ("right", "r", "rt")}
    signals = {"angle": ("angle", "ang"), "torque": ("torque", "moment", "trq"),
               "power": ("power", "pwr")}
    suffixes = {"angle": ("deg", "rad"), "torque": ("nm", "nmm", "knm"), "power": ("w",)}
    for side in SIDES:
        for joint in JOINTS:
            for signal, words in signals.items():
                target = channel_name(joint, signal, side)
                for s in sides[side]:
                    for w in words:
                        for alias in (f"{joint}_{w}_{s}", f"{s}_{joint}_{w}",
                                      f"{joint}_{s}_{w}"):
                            table[alias] = (target, "")
                            for unit in suffixes[signal]:
                                table[f"{alias}_{unit}"] = (target, unit)
    return table


ALIASES: dict[str, tuple[str, str]] = _alias_table()
"""Built-in column aliases (normalised: lower case, runs of spaces, ``-`` and ``.`` as ``_``)
→ (channel, unit implied by the name or ``''``). Canonical names match themselves."""


class UploadError(DomainError):
    """An unusable upload (code ``invalid_recording``, 422), or one the condition refuses (409).
    ``field`` is the column/channel (or parameter) at fault."""

    def __init__(self, message: str, field: str | None = None, status: int = 422) -> None:
        super().__init__("invalid_recording" if status == 422 else code_of_status(status),
                         message, field, status)


def _no_location(index: int | None, channel: str | None) -> str:
    return ""


@dataclass(frozen=True)
class ParsedUpload:
    """A validated recording (canonical channels, SI units, power completed) and its origin.

    ``locate(sample, channel)`` gives the file position of a sample and/or a channel
    (``"row 57, column 3 (hip_angle_left)"``) for errors found later, e.g. by the features.
    ``converted`` maps each channel whose unit was converted to the declared unit.
    """

    recording: Recording
    format: str
    delimiter: str | None = None
    locate: Callable[[int | None, str | None], str] = field(default=_no_location, repr=False)
    converted: dict[str, str] = field(default_factory=dict)


def _unit_key(unit: str) -> str:
    return re.sub(r"[\s.·⋅*\-]+", "", unit.strip().strip('"').lower())


def unit_factor(channel: str, unit: str) -> float | None:
    """The factor that converts values of ``channel`` in ``unit`` to its SI unit.

    1.0 for an empty unit or an unknown channel; None when ``unit`` cannot be converted.
    """
    expected = CHANNEL_UNITS.get(channel)
    key = _unit_key(unit)
    if not key or expected is None:
        return 1.0
    return UNIT_FACTORS.get(expected, {}).get(key)


def unit_ok(channel: str, unit: str) -> bool:
    """True when ``unit`` is the SI unit of ``channel``, empty, or convertible to it."""
    return unit_factor(channel, unit) is not None


def _name_key(name: str) -> str:
    return " ".join(name.strip().strip('"').strip("'").lower().split())


def check_channel_map(channel_map: Mapping[str, str] | None) -> dict[str, str]:
    """A channel map ``{file column: channel}`` checked and keyed by normalised column name.

    Targets are canonical channel names (``CHANNEL_UNITS``) or ``""`` to ignore the column.

    Raises:
        UploadError naming the column: an unknown target, or two columns with one target.
    """
    out: dict[str, str] = {}
    by_target: dict[str, str] = {}
    for column, target in (channel_map or {}).items():
        if not isinstance(column, str) or not isinstance(target, str) or not column.strip():
            raise UploadError(f"channel_map: {column!r} → {target!r}: columns and channels are "
                              "non-empty text", "channel_map")
        channel = target.strip().lower()
        if channel and channel not in CHANNEL_UNITS:
            raise UploadError(f"channel_map: column {column!r} → {target!r}: unknown channel; "
                              f"known channels: {_KNOWN}", column)
        if channel and channel in by_target:
            raise UploadError(f"channel_map: columns {by_target[channel]!r} and {column!r} both "
                              f"map to {channel}", column)
        if channel:
            by_target[channel] = column
        out[_name_key(column)] = channel
    return out


def resolve_column(name: str, channel_map: Mapping[str, str]) -> tuple[str | None, str] | None:
    """The channel of a file column: (channel or None when ignored, unit implied by the name).

    ``channel_map`` comes from :func:`check_channel_map`. None when the name is unknown.
    """
    key = _name_key(name)
    if key in channel_map:
        return (channel_map[key] or None, "")
    if key in CHANNEL_UNITS:
        return (key, "")
    return ALIASES.get(re.sub(r"[\s\-.]+", "_", key).strip("_"))


def _units_agree(channel: str, declared: list[tuple[str, str]]) -> tuple[str, float]:
    """One unit and its factor from the (where, unit) declarations of a column."""
    given = [(w, u.strip().strip('"')) for w, u in declared if _unit_key(u)]
    for where, unit in given:
        if unit_factor(channel, unit) is None:
            raise UploadError(f"{where}: unit {unit!r} for {channel} cannot be converted to "
                              f"{CHANNEL_UNITS[channel]}", channel)
    if not given:
        return "", 1.0
    (w0, u0) = given[0]
    for where, unit in given[1:]:
        if unit_factor(channel, unit) != unit_factor(channel, u0):
            raise UploadError(f"{where}: unit {unit!r} for {channel} contradicts {u0!r} "
                              f"({w0})", channel)
    return u0, float(unit_factor(channel, u0) or 1.0)


def _validated(
    rec: Recording, locate: Callable[[int | None, str | None], str]
) -> Recording:
    """``rec.validated()`` with the failing sample and channel translated to file positions."""
    try:
        return rec.validated()
    except RecordingError as exc:
        raise located_error(exc, locate, "") from None


def located_error(
    exc: RecordingError, locate: Callable[[int | None, str | None], str], lead: str
) -> UploadError:
    """``exc`` as an UploadError that starts with the file position ``locate`` gives, then
    ``lead``."""
    channel = exc.channel if exc.channel != "sample_rate" else None
    prefix = locate(exc.index, channel)
    return UploadError(f"{prefix}: {lead}{exc}" if prefix else f"{lead}{exc}",
                       exc.channel or None)


# --- CSV -------------------------------------------------------------------------------------


def _lines(raw: bytes) -> list[tuple[int, str]]:
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise UploadError(f"byte {exc.start}: the file is not UTF-8 text") from None
    out = []
    for number, line in enumerate(text.splitlines(), start=1):
        if line.strip() and not line.lstrip().startswith("#"):
            out.append((number, line))
    return out


def _delimiter(header: str, line_no: int) -> str:
    commas, semis = header.count(","), header.count(";")
    if not commas and not semis:
        raise UploadError(f"row {line_no}: the header must name the channels separated by ',' "
                          "or ';'", "header")
    return ";" if semis >= commas else ","


@dataclass(frozen=True)
class _Header:
    names: list[str]  # file column names as written (without a bracket unit)
    channels: list[str | None]  # the channel of each column (None: ignored)
    units: list[list[tuple[str, str]]]  # per column: (where, unit) declarations so far


def _header(cells: list[str], line_no: int, cmap: Mapping[str, str]) -> _Header:
    names: list[str] = []
    channels: list[str | None] = []
    units: list[list[tuple[str, str]]] = []
    for col, cell in enumerate(cells, start=1):
        text = cell.strip().strip('"').strip("'")
        m = _HEADER_UNIT.match(text)
        name = (m.group(1) if m else "").strip()
        if not name:
            raise UploadError(f"row {line_no}, column {col}: empty channel name in the header",
                              "header")
        found = (cmap[_name_key(text)] or None, "") if _name_key(text) in cmap \
            else resolve_column(name, cmap)
        if found is None:
            raise UploadError(f"row {line_no}, column {col} ({name.lower()!r}): unknown channel; "
                              f"known channels: {_KNOWN} (or give a channel_map)", name.lower())
        channel, implied = found
        if channel is not None and channel in channels:
            first = channels.index(channel) + 1
            what = f"channel {channel!r} appears twice" if name.lower() == channel \
                else f"{name!r} is {channel}, which column {first} already gives"
            raise UploadError(f"row {line_no}, column {col}: {what}", channel)
        declared = [(f"row {line_no}, column {col}", implied)]
        bracket = (m.group(2) or "").strip() if m else ""
        if bracket and (_name_key(text) not in cmap or channel is None
                        or unit_factor(channel, bracket) is not None):
            # a map keyed by the whole cell may hold brackets that are part of the name
            declared.append((f"row {line_no}, column {col}", bracket))
        names.append(name)
        channels.append(channel)
        units.append(declared)
    return _Header(names, channels, units)


def _number(cell: str, decimal_comma: bool) -> float:
    text = cell.strip().strip('"')
    if decimal_comma:
        text = text.replace(",", ".")
    return float(text)


def _is_units_row(cells: list[str], decimal_comma: bool) -> bool:
    for cell in cells:
        try:
            _number(cell, decimal_comma)
        except ValueError:
            continue
        return False
    return True


def _matrix(rows: list[tuple[int, list[str]]], labels: list[str], fields: list[str],
            keep: list[int], decimal_comma: bool) -> np.ndarray:
    """The numbers of columns ``keep`` (0-based), shape (rows, len(keep)); others are not read."""
    width = len(labels)
    for line_no, cells in rows:
        if len(cells) != width:
            raise UploadError(f"row {line_no}: {len(cells)} values, the header has {width} "
                              "columns", "row")
    try:
        cells_all = [cells[i] for _, cells in rows for i in keep]
        if decimal_comma:
            cells_all = [c.replace(",", ".") for c in cells_all]
        return np.array(cells_all, dtype=float).reshape(len(rows), len(keep))
    except ValueError:
        pass
    for line_no, cells in rows:  # slow path only to locate the bad cell
        for col in keep:
            try:
                _number(cells[col], decimal_comma)
            except ValueError:
                cell = cells[col].strip()
                what = "is empty" if not cell else f"{cell!r} is not a number"
                raise UploadError(f"row {line_no}, column {col + 1} ({labels[col]}): {what}",
                                  fields[col]) from None
    raise UploadError("the values could not be read as numbers")  # pragma: no cover


def _rate_from_time(t: np.ndarray, first_row: int, time_col: int) -> float:
    dt = np.diff(t)
    if dt.size == 0 or not np.all(np.isfinite(dt)):
        raise UploadError(f"row {first_row}, column {time_col} (time): the time column cannot "
                          "give a sample rate", "time")
    step = float(np.median(dt))
    if step <= 0:
        raise UploadError(f"row {first_row}, column {time_col} (time): time must increase",
                          "time")
    return round(1.0 / step, 6)


def _label(name: str, channel: str | None) -> str:
    return name if channel is None or name == channel else f"{name!r} = {channel}"


def parse_csv(
    raw: bytes, sample_rate: float | None = None, *, channel_map: Mapping[str, str] | None = None
) -> ParsedUpload:
    """Parse and validate a CSV recording (see module docstring); no file-name prefix."""
    cmap = check_channel_map(channel_map)
    lines = _lines(raw)
    if not lines:
        raise UploadError("row 1: the file is empty", "header")
    head_no, header_line = lines[0]
    delim = _delimiter(header_line, head_no)
    decimal_comma = delim == ";"
    head = _header(header_line.split(delim), head_no, cmap)
    body = [(n, line.split(delim)) for n, line in lines[1:]]
    if body and _is_units_row(body[0][1], decimal_comma):
        units_no, units = body.pop(0)
        if len(units) != len(head.names):
            raise UploadError(f"row {units_no}: {len(units)} units, the header has "
                              f"{len(head.names)} columns", "units")
        for col, unit in enumerate(units, start=1):
            head.units[col - 1].append((f"row {units_no}, column {col}", unit))
    factors: dict[str, float] = {}
    converted: dict[str, str] = {}
    for channel, declared in zip(head.channels, head.units, strict=True):
        if channel is not None:
            unit, factors[channel] = _units_agree(channel, declared)
            if factors[channel] != 1.0:
                converted[channel] = unit
    if len(body) < 2:
        raise UploadError(f"row {head_no}: a recording needs at least two rows of samples",
                          "row")
    pairs = list(zip(head.names, head.channels, strict=True))
    kept = [(i, c) for i, c in enumerate(head.channels) if c is not None]
    data = _matrix(body, [_label(n, c) for n, c in pairs], [c or n for n, c in pairs],
                   [i for i, _ in kept], decimal_comma)
    columns = {c: data[:, j] * factors[c] for j, (_, c) in enumerate(kept)}
    line_numbers = [n for n, _ in body]

    def locate(index: int | None, channel: str | None) -> str:
        where = []
        if index is not None and 0 <= index < len(line_numbers):
            where.append(f"row {line_numbers[index]}")
        elif index is None:
            where.append(f"row {head_no}")
        if channel in head.channels:
            i = head.channels.index(channel)
            where.append(f"column {i + 1} ({_label(head.names[i], channel)})")
        elif channel is not None:
            where.append(f"channel {channel}")
        return ", ".join(where)

    if sample_rate is None:
        if "time" not in columns:
            raise UploadError(f"row {head_no}: give the sample rate (?sample_rate=… in Hz) or a "
                              "time column", "sample_rate")
        sample_rate = _rate_from_time(columns["time"], body[0][0],
                                      head.channels.index("time") + 1)
    rec = _validated(Recording(float(sample_rate), columns), locate)
    return ParsedUpload(rec, "csv", delim, locate, converted)


# --- JSON ------------------------------------------------------------------------------------


def _json_channel(key: str, values: Any) -> np.ndarray:
    if not isinstance(values, list):
        raise UploadError(f"channels.{key}: must be a list of numbers", f"channels.{key}")
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise UploadError(f"channels.{key}[{i}]: {v!r} is not a number", f"channels.{key}")
    return np.asarray(values, dtype=float)


def _json_doc(raw: bytes) -> dict[str, Any]:
    try:
        doc = json.loads(raw.decode("utf-8-sig"))
    except UnicodeDecodeError as exc:
        raise UploadError(f"byte {exc.start}: the file is not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise UploadError(f"line {exc.lineno}, column {exc.colno}: invalid JSON ({exc.msg})",
                          "body") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("channels"), dict):
        raise UploadError("expected an object with 'channels': {name: [values]}", "channels")
    unknown = sorted(set(doc) - {"sample_rate", "channels", "units"})
    if unknown:
        raise UploadError(f"{unknown[0]}: unknown key {unknown[0]!r}", unknown[0])
    return doc


def parse_json(
    raw: bytes, sample_rate: float | None = None, *, channel_map: Mapping[str, str] | None = None
) -> ParsedUpload:
    """Parse and validate a JSON recording ``{sample_rate, channels: {name: [...]}, units?}``.

    ``units`` is keyed by the document's channel names (or the canonical channel names).
    """
    cmap = check_channel_map(channel_map)
    doc = _json_doc(raw)
    rate = sample_rate if sample_rate is not None else doc.get("sample_rate")
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not math.isfinite(rate):
        raise UploadError("sample_rate: sample_rate (Hz) must be a number", "sample_rate")
    units = doc.get("units") or {}
    if not isinstance(units, dict):
        raise UploadError("units: must be an object {channel: unit}", "units")
    keys: dict[str, str] = {}  # channel → document key
    declared: dict[str, list[tuple[str, str]]] = {}
    for key in doc["channels"]:
        found = resolve_column(str(key), cmap)
        if found is None:
            raise UploadError(f"channels.{key}: unknown channel; known channels: {_KNOWN} "
                              "(or give a channel_map)", f"channels.{key}")
        channel, implied = found
        if channel is None:
            continue
        if channel in keys:
            raise UploadError(f"channels.{key}: is {channel}, which channels.{keys[channel]} "
                              "already gives", f"channels.{key}")
        keys[channel] = key
        declared[channel] = [(f"channels.{key}", implied)]
    for name, unit in units.items():
        channel = next((c for c, k in keys.items() if k == name), None)
        if channel is None and name in keys:
            channel = name
        if channel is not None:
            declared[channel].append((f"units.{name}", str(unit)))
        elif name in CHANNEL_UNITS:  # a unit for a channel the document lacks: still checked
            _units_agree(name, [(f"units.{name}", str(unit))])
    channels: dict[str, np.ndarray] = {}
    converted: dict[str, str] = {}
    for channel, key in keys.items():
        unit, factor = _units_agree(channel, declared[channel])
        channels[channel] = _json_channel(key, doc["channels"][key]) * factor
        if factor != 1.0:
            converted[channel] = unit

    def locate(index: int | None, channel: str | None) -> str:
        name = f"channels.{keys.get(channel, channel)}" if channel is not None else "channels"
        return f"{name}[{index}] (sample {index})" if index is not None else name

    rec = _validated(Recording(float(rate), channels), locate)
    return ParsedUpload(rec, "json", None, locate, converted)


def with_file_name(exc: DomainError, filename: str | None) -> UploadError:
    """``exc`` as an UploadError whose message starts with ``filename`` (when given)."""
    if not filename and isinstance(exc, UploadError):
        return exc
    prefix = f"{filename}: " if filename else ""
    return UploadError(f"{prefix}{exc}", exc.field, exc.status)


def parse_upload(
    raw: bytes,
    fmt: str,
    sample_rate: float | None = None,
    *,
    channel_map: Mapping[str, str] | None = None,
    filename: str | None = None,
) -> ParsedUpload:
    """Parse and validate an uploaded recording file.

    Args:
        raw: the file's bytes (UTF-8 text).
        fmt: ``csv`` or ``json``.
        sample_rate: Hz; overrides the time column (CSV) or the document's value (JSON).
        channel_map: ``{file column: gaitloop channel}``, applied before the built-in aliases;
            an empty target ignores the column.
        filename: the uploaded file's name; every error message starts with it.

    Returns:
        A :class:`ParsedUpload` whose recording holds canonical channels in SI units.

    Raises:
        UploadError naming the file, row and column (``field``: the channel or parameter).
    """
    try:
        if fmt == "csv":
            return parse_csv(raw, sample_rate, channel_map=channel_map)
        if fmt == "json":
            return parse_json(raw, sample_rate, channel_map=channel_map)
        raise UploadError(f"unknown format {fmt!r}; use csv or json", "format")
    except UploadError as exc:
        raise with_file_name(exc, filename) from None
