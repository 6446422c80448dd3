"""Per-trial records of `simulate trials` and the paired comparison of two runs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from gaitloop.cli import app
from gaitloop.sim.pairing import paired_reached, trial_records
from gaitloop.sim.trials import TrialResult, TrialStep


def _trial(subject: str, scenario: int, reached_at: int | None, steps: int = 3) -> TrialResult:
    t = TrialResult(subject, scenario, "forward")
    for i in range(steps):
        last = i == steps - 1
        t.steps.append(TrialStep(i, np.zeros(7), np.full(4, 2), reached_at == i, 3.0 - i,
                                 setting=None if last else "speed", direction=1,
                                 stop=last and reached_at is not None,
                                 reason="converged" if last and reached_at is not None else None))
    return t


def _records(reached: list[int | None]) -> list[dict]:
    return trial_records([_trial(f"T-{i // 10 + 1:02d}", i % 10 + 1, r) for i, r in enumerate(reached)])


def test_records_say_when_each_trial_was_reached_and_how_it_ended() -> None:
    recs = trial_records([_trial("T-01", 3, 2), _trial("T-02", 5, None, steps=4)])
    assert recs[0] == {"subject": "T-01", "scenario": 3, "reached_at": 2, "adaptations": 2,
                       "end": "converged", "gt_start": 3.0, "gt_end": 1.0}
    assert recs[1]["reached_at"] is None and recs[1]["end"] == "cap" and recs[1]["adaptations"] == 3


def test_sign_test_counts_only_discordant_pairs() -> None:
    a = _records([1] * 12 + [None] * 2 + [1] * 6)   # 18 reached
    b = _records([None] * 12 + [1] * 2 + [1] * 6)   # 8 reached; 12 only a, 2 only b
    out = paired_reached(a, b)
    assert (out["pairs"], out["reached_a"], out["reached_b"]) == (20, 18, 8)
    assert (out["only_a"], out["only_b"]) == (12, 2)
    assert out["p"] == pytest.approx(2 * sum(math.comb(14, k) for k in range(3)) / 2**14)
    same = paired_reached(a, a)
    assert (same["only_a"], same["only_b"], same["p"]) == (0, 0, 1.0)


def test_runs_on_different_trials_are_refused() -> None:
    a = _records([1, 1, None])
    b = _records([1, None, None, 1])
    with pytest.raises(ValueError, match="same trials"):
        paired_reached(a, b)


def test_trials_output_keeps_a_record_per_trial_and_strategy() -> None:
    from gaitloop.sim.closed_loop import run_study_trials
    from gaitloop.sim.study import simulate_study

    dataset = simulate_study(3, seed=31).to_dataset()
    out = run_study_trials(dataset, 1, seed=4, scenarios=[1, 6], cap=4, recommender="paper")
    assert set(out["trials"]) == {"paper", "heuristic", "mean_reversion", "random", "oracle", "oracle_jump"}
    for name, recs in out["trials"].items():
        assert [(r["subject"], r["scenario"]) for r in recs] == [("T-01", 1), ("T-01", 6)], name
        reached = sum(r["reached_at"] is not None for r in recs)  # Table VII: a count of trials
        summary = out["baselines"][name]["reached"] if name != "paper" else out["reached"]
        assert reached == summary


def test_compare_command_pairs_two_saved_runs(tmp_path) -> None:
    runner = CliRunner()
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps({"trials": {"forward": _records([1, 1, None, 2])}}))
    b.write_text(json.dumps({"trials": {"heuristic": _records([None, 1, None, None])}}))
    res = runner.invoke(app, ["simulate", "compare", str(a), str(b), "--against", "heuristic",
                              "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert (out["only_a"], out["only_b"], out["pairs"]) == (2, 0, 4)
    text = runner.invoke(app, ["simulate", "compare", str(a), str(b), "--against", "heuristic"])
    assert text.exit_code == 0 and "only_a: 2" in text.output and "{" not in text.output
    # clear one-line errors: unknown strategy, a run without records, a missing file
    res = runner.invoke(app, ["simulate", "compare", str(a), str(b)])
    assert res.exit_code == 2 and "no strategy 'forward'" in res.output
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"reached": 0.5}))
    res = runner.invoke(app, ["simulate", "compare", str(a), str(old)])
    assert res.exit_code == 2 and "no per-trial records" in res.output
    res = runner.invoke(app, ["simulate", "compare", str(a), str(tmp_path / "nope.json")])
    assert res.exit_code == 2 and "cannot read" in res.output
