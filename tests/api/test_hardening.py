"""Hardening (issue 22, docs/reliability.md "Hardening"), on SQLite and PostgreSQL where the
database matters: CSV exports neutralise formula-like text and import it back unchanged."""

from __future__ import annotations

import csv
import io
import zipfile

import pytest

from gaitloop.services.export_csv import neutralise, restore
from gaitloop.services.imports import read_package
from tests.api.conftest import API, IPG, new_session, new_subject

# ---------------------------------------------------------------------------------------------
# Item 6: CSV injection

FORMULAS = ["=cmd|' /C calc'!A0", "+1+2", "-2+3", "@SUM(A1:A9)", "\tTAB", "\rCR",
            "=HYPERLINK(\"http://x\")"]
HARMLESS = ["", "plain", "S-07", "-5", "+1.5e3", "3.25", "a=b", "'quoted", "'", "''"]
AMBIGUOUS = ["'=already", "''+x", "'-1"]  # the apostrophe a neutralised cell would carry


@pytest.mark.parametrize("text", FORMULAS)
def test_formula_like_text_gets_an_apostrophe(text: str) -> None:
    assert neutralise(text) == "'" + text
    assert restore(neutralise(text)) == text


@pytest.mark.parametrize("text", HARMLESS + AMBIGUOUS)
def test_neutralisation_round_trips_every_text(text: str) -> None:
    assert restore(neutralise(text)) == text
    if text in HARMLESS:
        assert neutralise(text) == text


def _table(zf: zipfile.ZipFile, name: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(zf.read(f"{name}.csv").decode("utf-8"))))


def test_exported_csv_neutralises_text_and_imports_it_back(client_as) -> None:
    client = client_as("therapist")
    subject = new_subject(client, physiological_settings={**IPG, "hip_offset": -3.0})
    notes = "=cmd|' /C calc'!A0"
    session = new_session(client, subject["id"], hardware_notes=notes)
    settings = {**IPG, "hip_offset": -4.0}
    res = client.post(f"{API}/sessions/{session['id']}/conditions",
                      json={"settings": settings, "label": "@SUM(A1)"})
    assert res.status_code == 201, res.text

    res = client_as("researcher").get(f"{API}/study/export")
    assert res.status_code == 200, res.text
    with zipfile.ZipFile(io.BytesIO(res.content)) as zf:
        sessions, conditions = _table(zf, "sessions"), _table(zf, "conditions")
        subjects = _table(zf, "subjects")
    assert sessions[0]["hardware_notes"] == "'" + notes
    assert conditions[0]["set_group"] == "'@SUM(A1)"
    # numbers stay numbers: a negative setting is not text and is written as is
    assert conditions[0]["hip_offset"] == "-4.0"
    assert subjects[0]["ipg_hip_offset"] == "-3.0"

    tables, _ = read_package(res.content)  # what `gaitloop import package` reads
    assert tables["sessions"][0]["hardware_notes"] == notes
    assert tables["conditions"][0]["set_group"] == "@SUM(A1)"
    assert tables["conditions"][0]["hip_offset"] == -4.0
