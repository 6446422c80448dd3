"""Simulated study: reproducible, tidy round trip, CLI."""

from __future__ import annotations

import json

import numpy as np
import typer
from typer.testing import CliRunner

from gaitloop.cli.sim import register
from gaitloop.formats.simulated_study import study_tables
from gaitloop.formats.tidy import read_tidy, tidy_arrays, write_tidy
from gaitloop.sim.study import simulate_study


def test_study_is_reproducible_and_round_trips_through_tidy_tables(tmp_path) -> None:
    a = simulate_study(1, seed=21)
    b = simulate_study(1, seed=21)
    arr_a, arr_b = a.arrays(), b.arrays()
    for k in arr_a:
        np.testing.assert_array_equal(arr_a[k], arr_b[k])
    assert arr_a["features"].shape == (64, 4, 12) and set(arr_a["rater"]) == {"T1", "T2"}
    write_tidy(tmp_path, study_tables(a))
    back = tidy_arrays(read_tidy(tmp_path))
    np.testing.assert_allclose(back["features"], arr_a["features"], rtol=1e-12)
    np.testing.assert_array_equal(back["ratings"], arr_a["ratings"])
    np.testing.assert_array_equal(back["settings"], arr_a["settings"])
    np.testing.assert_array_equal(back["physiological"]["S-01"], a.ipg()["S-01"])


def test_cli_simulate_study_json(tmp_path) -> None:
    app = typer.Typer()
    register(app)
    res = CliRunner().invoke(
        app, ["simulate", "study", "--subjects", "1", "--seed", "3", "--out", str(tmp_path), "--json"]
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["conditions"] == 32
    assert (tmp_path / "ratings.csv").read_text().count("\n") == 1 + 32 * 2 * 4
