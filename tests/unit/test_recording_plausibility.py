"""Impossible recordings are refused with the file, row and column (issue 22, item 7): degrees
without a declared unit, angles scaled ×1000 but labelled rad, a torque of 1e39 (which float32
storage would turn into inf)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from gaitloop.formats.recording_files import UploadError, parse_upload

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "recording.csv"


def _scaled(column: str, factor: float, row: int | None = None) -> bytes:
    lines = EXAMPLE.read_text().splitlines()
    names = lines[0].split(",")
    j = names.index(column)
    for i in range(2, len(lines)):
        if row is None or i == row - 1:
            cells = lines[i].split(",")
            cells[j] = repr(float(cells[j]) * factor)
            lines[i] = ",".join(cells)
    return ("\n".join(lines) + "\n").encode()


def test_the_si_example_is_plausible() -> None:
    assert parse_upload(EXAMPLE.read_bytes(), "csv").recording.n_samples > 0


@pytest.mark.parametrize(("column", "factor", "words"), [
    ("hip_angle_left", 57.29577951308232, "declare them: a [deg] unit"),
    ("knee_angle_right", 1000.0, "beyond the plausible ±3.14159 rad of a joint angle"),
    ("hip_torque_left", 1e3, "N·mm or mW must be declared"),
])
def test_implausible_channels_are_refused_naming_row_and_column(column: str, factor: float,
                                                                words: str) -> None:
    with pytest.raises(UploadError, match=re.escape(words)) as err:
        parse_upload(_scaled(column, factor), "csv", filename="lab.csv")
    message = str(err.value)
    assert message.startswith("lab.csv: row ") and column in message and err.value.field == column


def test_a_torque_of_1e39_is_refused_before_it_becomes_inf() -> None:
    body = _scaled("knee_torque_left", 1.0)
    lines = body.decode().splitlines()
    names = lines[0].split(",")
    cells = lines[10].split(",")
    cells[names.index("knee_torque_left")] = "1e39"
    lines[10] = ",".join(cells)
    with pytest.raises(UploadError, match="row 11, column") as err:
        parse_upload(("\n".join(lines) + "\n").encode(), "csv", filename="lab.csv")
    assert err.value.field == "knee_torque_left"
