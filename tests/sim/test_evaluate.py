"""``gaitloop evaluate`` on a small seeded simulated study: Table III keeps its order, the
mean-reversion baseline is reported beside Table V, and the output is strict JSON with
``[mean, sd]`` leaves keyed ``S3``/``S2``, ``d31``/``d32``/``d21`` and ``c1``/``c2``/``c3``."""

from __future__ import annotations

import json

import pytest

from gaitloop.sim.evaluation import evaluate_study
from gaitloop.sim.study import simulate_study


@pytest.fixture(scope="module")
def result():
    dataset = simulate_study(5, seed=21).to_dataset()
    return evaluate_study(dataset, splits=3, seed=2, workers=1)


def test_table3_keeps_its_order(result) -> None:
    for phase in ("overall",):
        row = result["table3"]["S3"][phase]
        d31, d32, d21 = row["d31"][0], row["d32"][0], row["d21"][0]
        assert d31 > d32 > 0, row
        assert d21 > 0, row


def test_command_json_shape_and_mean_reversion_beside_table5(result) -> None:
    json.loads(json.dumps(result, allow_nan=False))  # strict JSON (NaN → null)
    assert set(result["table3"]) == {"S3", "S2"}
    assert set(result["table3"]["S3"]) == {"HS", "MS", "TO", "MSW", "overall"}
    assert set(result["table3"]["S2"]["HS"]) == {"d31", "d32", "d21"}
    assert len(result["table4"]["overall"]) == 2 and "hip_rom" in result["table4"]
    assert {"S3", "S2", "mean_reversion"} <= set(result["table5"])
    rows = {"no_adaptation", "hip_rom", "hip_offset", "knee_rom", "knee_offset", "speed",
            "orthosis_speed", "bws", "multiple", "overall"}
    for key in ("S3", "S2", "mean_reversion"):
        assert set(result["table5"][key]) == rows
        assert set(result["table5"][key]["overall"]) == {"c1", "c2", "c3"}
        c = [result["table5"][key]["overall"][k][0] for k in ("c1", "c2", "c3")]
        assert abs(sum(c) - 100.0) < 1e-6


def test_cli_evaluate_json(tmp_path) -> None:
    import typer
    from typer.testing import CliRunner

    from gaitloop.cli.sim import register
    from gaitloop.formats.simulated_study import study_tables
    from gaitloop.formats.tidy import write_tidy

    app = typer.Typer()
    register(app)
    write_tidy(tmp_path, study_tables(simulate_study(2, seed=5)))
    out = CliRunner().invoke(app, ["evaluate", "--data", str(tmp_path), "--splits", "1", "--seed", "0",
                                     "--workers", "1", "--json"])
    assert out.exit_code == 0, out.output
    d = json.loads(out.stdout.strip().splitlines()[-1])
    assert {"table3", "table4", "table5"} <= set(d) and "mean_reversion" in d["table5"]


def test_cli_evaluate_prints_text_by_default(tmp_path) -> None:
    """Text by default, the same on every command; JSON only with --json (issue 21, item 10)."""
    import typer
    from typer.testing import CliRunner

    from gaitloop.cli.sim import register
    from gaitloop.formats.simulated_study import study_tables
    from gaitloop.formats.tidy import write_tidy

    app = typer.Typer()
    register(app)
    write_tidy(tmp_path, study_tables(simulate_study(2, seed=5)))
    out = CliRunner().invoke(app, ["evaluate", "--data", str(tmp_path), "--splits", "1",
                                   "--seed", "0", "--workers", "1"])
    assert out.exit_code == 0, out.output
    assert "Table III (S3)" in out.output and "C1 same setting and direction" in out.output
    assert "1 splits of" in out.output  # said before the run starts
    assert not out.stdout.lstrip().startswith("{")
