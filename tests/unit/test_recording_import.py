"""Recording files from other systems: aliases, channel maps, unit conversion, file-named errors.

The example recording (docs/examples/recording.csv, SI) is rewritten as another system would write
it — other column names, degrees, N·mm, milliseconds — and must give the same signals and the same
Table II features.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from gaitloop.core.features import extract_features
from gaitloop.formats.recording_files import (
    ALIASES,
    UploadError,
    check_channel_map,
    parse_upload,
    resolve_column,
    unit_factor,
)

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "recording.csv"
NAMES = EXAMPLE.read_text().splitlines()[0].split(",")
DATA = np.loadtxt(EXAMPLE, delimiter=",", skiprows=2)

# how another system might call (and scale) each channel: (column header, factor from SI)
FOREIGN = {
    "time": ("Time [ms]", 1e3),
    "gait_index": ("GI", 1.0),
    "hip_angle_left": ("Left Hip Angle [deg]", 180 / math.pi),
    "hip_angle_right": ("hip_angle_r_deg", 180 / math.pi),
    "hip_power_left": ("hip_power_l [mW]", 1e3),
    "hip_power_right": ("right-hip-power", 1.0),
    "hip_torque_left": ("hip_moment_left [N·mm]", 1e3),
    "hip_torque_right": ("HIP_TORQUE_R (Nmm)", 1e3),
    "knee_angle_left": ("l_knee_angle [°]", 180 / math.pi),
    "knee_angle_right": ("knee right angle [degrees]", 180 / math.pi),
    "knee_power_left": ("knee_power_left [kW]", 1e-3),
    "knee_power_right": ("knee_pwr_r", 1.0),
    "knee_torque_left": ("knee_torque_left [kN·m]", 1e-3),
    "knee_torque_right": ("Knie rechts Moment", 1e3),
}
KNIE_MAP = {"Knie rechts Moment": "knee_torque_right"}


def _csv(headers: list[str], data: np.ndarray, units: list[str] | None = None) -> bytes:
    lines = [",".join(headers)]
    if units is not None:
        lines.append(",".join(units))
    lines += [",".join(f"{v:.17g}" for v in row) for row in data]
    return ("\n".join(lines) + "\n").encode()


def _foreign_csv() -> tuple[bytes, list[str]]:
    headers = [FOREIGN[n][0] for n in NAMES]
    scaled = DATA * np.array([FOREIGN[n][1] for n in NAMES])
    units = ["" for _ in NAMES]
    units[NAMES.index("knee_torque_right")] = "N mm"  # declared in the units row instead
    return _csv(headers, scaled, units), headers


def _features(raw: bytes, fmt: str = "csv", **kw: object) -> np.ndarray:
    rec = parse_upload(raw, fmt, **kw).recording  # type: ignore[arg-type]
    return extract_features(rec, 15.0).mean_legs()


def test_foreign_names_and_units_give_the_si_signals_and_features() -> None:
    raw, _ = _foreign_csv()
    parsed = parse_upload(raw, "csv", channel_map=KNIE_MAP, filename="other.csv")
    reference = parse_upload(EXAMPLE.read_bytes(), "csv").recording
    assert set(parsed.recording.channels) == set(reference.channels)
    assert parsed.recording.sample_rate == pytest.approx(100.0)
    for name, values in reference.channels.items():
        np.testing.assert_allclose(parsed.recording[name], values, rtol=1e-12, atol=1e-12,
                                   err_msg=name)
    assert parsed.converted["hip_angle_left"] == "deg"
    assert parsed.converted["knee_torque_right"] == "N mm"
    np.testing.assert_allclose(_features(raw, channel_map=KNIE_MAP),
                               _features(EXAMPLE.read_bytes()), rtol=1e-10, atol=1e-12)


def test_json_with_aliases_units_and_a_map() -> None:
    doc = {"sample_rate": 100,
           "channels": {("t" if n == "time" else f"x_{n}"): DATA[:, i].tolist()
                        for i, n in enumerate(NAMES)},
           "units": {"x_hip_angle_left": "rad"}}
    doc["channels"]["x_hip_angle_left"] = (DATA[:, NAMES.index("hip_angle_left")] * 180 / math.pi
                                           ).tolist()
    doc["units"]["x_hip_angle_left"] = "deg"
    cmap = {f"x_{n}": n for n in NAMES if n != "time"}
    got = _features(json.dumps(doc).encode(), "json", channel_map=cmap)
    np.testing.assert_allclose(got, _features(EXAMPLE.read_bytes()), rtol=1e-10, atol=1e-12)


def test_a_map_can_ignore_a_column_and_ignored_columns_are_not_read() -> None:
    headers = [*NAMES, "ankle_angle_left"]
    data = np.column_stack([DATA, np.zeros(len(DATA))])
    raw = _csv(headers, data)
    with pytest.raises(UploadError, match=r"column 15 \('ankle_angle_left'\): unknown channel"):
        parse_upload(raw, "csv")
    parsed = parse_upload(raw, "csv", channel_map={"ankle_angle_left": ""})
    assert "ankle_angle_left" not in parsed.recording.channels


def test_aliases_are_unambiguous_and_resolve_to_canonical_channels() -> None:
    from gaitloop.core.signals import CHANNEL_UNITS

    assert {c for c, _ in ALIASES.values()} <= set(CHANNEL_UNITS)
    assert resolve_column("time_s", {}) == ("time", "")
    assert resolve_column("Time", {}) == ("time", "")
    assert resolve_column("left_hip_angle", {}) == ("hip_angle_left", "")
    assert resolve_column("hip-left-angle", {}) == ("hip_angle_left", "")
    assert resolve_column("knee_torque_r_nmm", {}) == ("knee_torque_right", "nmm")
    assert resolve_column("hip_left", {}) is None  # angle, torque or power? not guessed
    assert resolve_column("hip", {}) is None


@pytest.mark.parametrize(("channel", "unit", "factor"), [
    ("hip_angle_left", "deg", math.pi / 180), ("hip_angle_left", "°", math.pi / 180),
    ("hip_angle_left", "Degrees", math.pi / 180), ("knee_torque_left", "N·mm", 1e-3),
    ("knee_torque_left", "Nmm", 1e-3), ("knee_torque_left", "kN·m", 1e3),
    ("knee_torque_left", "N*m", 1.0), ("hip_power_left", "mW", 1e-3),
    ("hip_power_left", "kW", 1e3), ("time", "ms", 1e-3), ("gait_index", "%", 1.0),
    ("hip_angle_left", "", 1.0),
])
def test_unit_factors(channel: str, unit: str, factor: float) -> None:
    assert unit_factor(channel, unit) == pytest.approx(factor)


@pytest.mark.parametrize(("channel", "unit"), [
    ("hip_angle_left", "N·m"), ("knee_torque_left", "kg"), ("time", "min"), ("gait_index", "rad"),
])
def test_units_that_cannot_be_converted(channel: str, unit: str) -> None:
    assert unit_factor(channel, unit) is None


def test_map_targets_are_checked_naming_the_column() -> None:
    with pytest.raises(UploadError, match=r"column 'HipL' → 'hip_angel_left': unknown channel"):
        check_channel_map({"HipL": "hip_angel_left"})
    with pytest.raises(UploadError, match=r"columns 'HipL' and 'Hip L' both map to hip_angle_left"):
        check_channel_map({"HipL": "hip_angle_left", "Hip L": "hip_angle_left"})


def _lines() -> list[str]:
    return EXAMPLE.read_text().splitlines()


def _with(lines: list[str], row: int, col: int, value: str) -> bytes:
    out = list(lines)
    cells = out[row - 1].split(",")
    cells[col - 1] = value
    out[row - 1] = ",".join(cells)
    return "\n".join(out).encode()


@pytest.mark.parametrize(("raw", "kw", "expected", "field"), [
    (_with(_lines(), 2, 3, "furlong"), {}, ("walk.csv: row 2, column 3: unit 'furlong' for "
     "hip_angle_left cannot be converted to rad"), "hip_angle_left"),
    (_with(_with(_lines(), 1, 3, "hip_angle_left [deg]").decode().splitlines(), 2, 3, "rad"), {},
     "walk.csv: row 2, column 3: unit 'rad' for hip_angle_left contradicts 'deg' (row 1, column 3)",
     "hip_angle_left"),
    (_with(_lines(), 1, 4, "left_hip_angle"), {}, ("walk.csv: row 1, column 4: 'left_hip_angle' is "
     "hip_angle_left, which column 3 already gives"), "hip_angle_left"),
    (_with(_lines(), 1, 4, "HR"), {"channel_map": {"HR": "hip_angle_left"}}, ("walk.csv: row 1, "
     "column 4: 'HR' is hip_angle_left, which column 3 already gives"), "hip_angle_left"),
    (EXAMPLE.read_bytes(), {"channel_map": {"gait_index": "gait"}}, ("walk.csv: channel_map: column "
     "'gait_index' → 'gait': unknown channel"), "gait_index"),
    (_with(_lines(), 1, 10, "HR"), {"channel_map": {"HR": ""}}, ("walk.csv: row 1, channel "
     "knee_angle_right: missing channel(s): knee_angle_right"), "knee_angle_right"),
    (_with(_with(_lines(), 1, 3, "HL").decode().splitlines(), 40, 3, "x"),
     {"channel_map": {"HL": "hip_angle_left"}},
     "walk.csv: row 40, column 3 ('HL' = hip_angle_left): 'x' is not a number", "hip_angle_left"),
    (_with(_with(_lines(), 1, 3, "HL").decode().splitlines(), 40, 3, "nan"),
     {"channel_map": {"HL": "hip_angle_left"}},
     ("walk.csv: row 40, column 3 ('HL' = hip_angle_left): channel hip_angle_left has a "
     "non-finite value at sample 37"), "hip_angle_left"),
])
def test_refusals_name_file_row_and_column(raw: bytes, kw: dict, expected: str, field: str) -> None:
    with pytest.raises(UploadError) as info:
        parse_upload(raw, "csv", filename="walk.csv", **kw)
    assert str(info.value).startswith(expected), str(info.value)
    assert info.value.field == field


def test_json_refusals_name_the_file_and_the_channel() -> None:
    doc = {"sample_rate": 100, "channels": {"gi": [1.0, 2.0], "GI": [1.0, 2.0]}}
    with pytest.raises(UploadError, match=r"^rec.json: channels.GI: is gait_index, which "
                                          r"channels.gi already gives"):
        parse_upload(json.dumps(doc).encode(), "json", filename="rec.json")
    doc = {"sample_rate": 100, "channels": {"gi": [1.0]}, "units": {"gi": "rad"}}
    with pytest.raises(UploadError, match=r"^rec.json: units.gi: unit 'rad' for gait_index"):
        parse_upload(json.dumps(doc).encode(), "json", filename="rec.json")
