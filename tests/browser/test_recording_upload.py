"""Therapist: upload a set's recording from another system (other column names, degrees) with a
transient of 0 s; the note confirms it, the stored features record it, and a refusal names the
file. The form's fields have labels and 44-px targets."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from playwright.sync_api import expect

from tests.browser.conftest import query, sign_in

pytestmark = pytest.mark.browser
EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "recording.csv"


def _foreign_csv() -> bytes:
    lines = EXAMPLE.read_text().splitlines()
    names = lines[0].split(",")
    data = np.loadtxt(lines[2:], delimiter=",")
    header = []
    for i, n in enumerate(names):
        if "angle" in n:
            data[:, i] *= 180 / np.pi
            header.append(n.replace("_left", "_l").replace("_right", "_r") + " [deg]")
        else:
            header.append("time_s" if n == "time" else n)
    rows = [",".join(f"{v:.10g}" for v in row) for row in data]
    return ("\n".join([",".join(header), *rows]) + "\n").encode()


def test_therapist_uploads_a_foreign_recording_with_a_transient(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "therapist")
    page.locator(".subject-btn").first.click()
    page.get_by_role("button", name="Start Table VIII session").click()
    page.wait_for_url(re.compile(r"#/collect/session/\d+$"))
    session_id = int(page.url.rsplit("/", 1)[1])
    transient = page.get_by_label("Transient (s)")
    expect(transient).to_have_value("15")
    expect(page.get_by_label("Channel map (optional)")).to_be_visible()
    for control in (transient, page.get_by_label("Channel map (optional)"),
                    page.get_by_role("button", name="Upload recording")):
        assert control.bounding_box()["height"] >= 44
    page.get_by_label("Recording file (CSV or JSON)").set_input_files(
        files=[{"name": "lokomat-set1.csv", "mimeType": "text/csv", "buffer": _foreign_csv()}])
    transient.fill("0")
    page.get_by_role("button", name="Upload recording").click()
    expect(page.get_by_test_id("upload-note")).to_contain_text(
        "Stored lokomat-set1.csv: 20.0 s at 100 Hz, features after 0 s transient")
    rows = query(app_server, "SELECT r.features FROM recordings r JOIN conditions c ON "
                             "c.id = r.condition_id WHERE c.session_id = :s", s=session_id)
    assert len(rows) == 1
    stored = rows[0][0] if isinstance(rows[0][0], dict) else json.loads(rows[0][0])
    assert stored["skip_s"] == 0.0
    # the same set again: refused, and the message starts with the file's name
    page.get_by_label("Recording file (CSV or JSON)").set_input_files(
        files=[{"name": "again.csv", "mimeType": "text/csv", "buffer": _foreign_csv()}])
    page.get_by_role("button", name="Upload recording").click()
    expect(page.get_by_role("alert").filter(has_text="again.csv")).to_contain_text(
        "again.csv: condition")
