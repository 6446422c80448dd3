"""The export's CSV form reads back cells larger than the csv module's default 128 KiB field
limit (a 16-subject model's parameters are ≈ 350 kB of JSON)."""

from __future__ import annotations

from gaitloop.formats.tables_csv import csv_text, read_csv_table


def test_a_cell_over_128_kib_reads_back() -> None:
    params = {"W": [[i * 0.001 + j for j in range(40)] for i in range(600)]}
    text = csv_text("models", [{"model_version": 1, "status": "ready", "parameters": params}])
    assert len(text) > 131072
    (row,) = read_csv_table("models", text)
    assert row["parameters"] == params and row["model_version"] == 1
