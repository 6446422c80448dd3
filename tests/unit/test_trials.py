"""Table VII metrics and agreement counts on hand-made trials."""

from __future__ import annotations

import json

import pytest

from gaitloop.core.trials import ROW_KEYS, StepRecord, TrialRecord, table7, table7_by_strategy


def _trial(subject: str, sums: list[float], phys_at: int | None, stop_at: int | None = None,
           responses: list[str | None] | None = None, strategy: str = "paper") -> TrialRecord:
    responses = responses or [None] * len(sums)
    steps = tuple(
        StepRecord(
            ratings_sum=s,
            response=responses[k],
            therapist_physiological=(k == phys_at),
            algorithm_stop=(k == stop_at),
            setting="knee_rom" if k < len(sums) - 1 else None,
            direction=1 if k < len(sums) - 1 else 0,
        )
        for k, s in enumerate(sums)
    )
    return TrialRecord(subject=subject, steps=steps, strategy=strategy)


def test_table7_hand_computed() -> None:
    a = _trial("S1", [6, 8, 8, 11], phys_at=3, stop_at=3, responses=["agree", "unsure", "agree", None])
    b = _trial("S1", [7, 6, 9], phys_at=2, responses=["disagree", "agree", None])
    c = _trial("S2", [5, 6, 6, 7, 7], phys_at=None, stop_at=4)  # never judged physiological
    t = table7([a, b, c])
    s1 = t["subjects"]["S1"]
    assert s1["trials"] == 2 and s1["apt"] == pytest.approx(2.5)
    # adaptations of S1: +2, 0, +3, −1, +3 → improved 3/5, not degraded 4/5
    assert s1["improved"] == pytest.approx(60.0) and s1["not_degraded"] == pytest.approx(80.0)
    assert (s1["agree"], s1["disagree"], s1["unsure"]) == (3, 1, 1)
    s2 = t["subjects"]["S2"]
    assert s2["apt"] is None and s2["not_reached"] == 1 and s2["adaptations_not_reached"] == 4
    assert s2["no_response"] == 4 and s2["apt_algorithm"] == 4
    o = t["overall"]
    assert o["trials"] == 3 and o["apt"] == pytest.approx(2.5) and o["reached"] == 2
    assert o["reached_share"] == pytest.approx(200 / 3) and list(o) == list(ROW_KEYS)
    # all 9 adaptations: +2,0,+3,−1,+3,+1,0,+1,0 → 5 up, 8 not down
    assert o["improved"] == pytest.approx(500 / 9) and o["not_degraded"] == pytest.approx(800 / 9)
    assert o["apt_algorithm"] == pytest.approx(3.5) and o["algorithm_not_reached"] == 1


def test_physiological_at_start_counts_zero() -> None:
    t = table7([_trial("S1", [12], phys_at=0)])
    assert t["overall"]["apt"] == 0 and t["overall"]["improved"] is None  # None, never NaN
    json.dumps(t, allow_nan=False)


def test_by_strategy_and_validation() -> None:
    recs = [_trial("S1", [6, 7], 1), _trial("S1", [6, 5], None, strategy="random")]
    by = table7_by_strategy(recs)
    assert set(by) == {"paper", "random"} and by["random"]["overall"]["improved"] == 0.0
    with pytest.raises(ValueError, match="response"):
        StepRecord(ratings_sum=8, response="maybe")
    with pytest.raises(ValueError, match="initial measurement"):
        TrialRecord(subject="S1", steps=())
    with pytest.raises(ValueError, match="at least one"):
        table7([])


def test_unrated_steps_keep_their_index_and_leave_their_adaptations_out() -> None:
    # step 0 not rated, judged physiological at step 2; answers at steps 0 and 1
    t = _trial("S1", [None, 8, 10, None, 11], phys_at=2, stop_at=1,  # type: ignore[list-item]
               responses=["agree", "agree", None, None, None])
    row = table7([t])["overall"]
    assert row["apt"] == 2 and row["apt_algorithm"] == 1  # indices of the trial, not renumbered
    assert row["agree"] == 2
    # only 8 → 10 has both sides rated
    assert row["adaptations"] == 1 and row["improved"] == 100.0
    with pytest.raises(ValueError, match="finite"):
        StepRecord(ratings_sum=float("nan"))


def test_records_from_rows_keeps_unrated_steps() -> None:
    from gaitloop.exports.study_tables import records_from_rows

    def step(index: int, total: int | None, phys: bool = False) -> dict:
        return {"index": index, "ratings_sum": total, "response": None, "algorithm_stop": False,
                "therapist_physiological": phys, "applied_setting": None,
                "applied_direction": 0}

    rows = [{"trial": 1, "subject": "S1", "strategy": "paper", "scenario": None,
             "steps": [step(1, 9, phys=True), step(0, None)]},
            {"trial": 2, "subject": "S1", "strategy": "paper", "scenario": None,
             "steps": [step(0, None)]}]
    records, skipped = records_from_rows(rows)
    assert skipped == 1 and len(records) == 1
    assert [s.ratings_sum for s in records[0].steps] == [None, 9.0]
    assert records[0].first("therapist_physiological") == 1


def test_report_timeline_marks_the_physiological_step_where_it_was_measured() -> None:
    import re

    from gaitloop.exports.report import timeline_svg

    def step(index: int, total: int | None, phys: bool = False) -> dict:
        return {"index": index, "ratings_sum": total, "response": None, "algorithm_stop": False,
                "therapist_physiological": phys, "applied_setting": None,
                "applied_direction": 0}

    # step 0 unrated; rated at 1 and 2; judged physiological at step 2
    svg = timeline_svg({"trial": 5, "subject": "S1", "strategy": "paper", "scenario": None,
                        "steps": [step(0, None), step(1, 8), step(2, 11, phys=True)]})
    circles = [float(v) for v in re.findall(r"<circle cx='([\d.]+)'", svg)]
    rect_x = float(re.search(r"<rect x='([\d.]+)'", svg).group(1))  # type: ignore[union-attr]
    assert len(circles) == 2
    assert rect_x + 6 == pytest.approx(circles[1])  # under step 2's point, not step 1's
    assert circles[0] > 34 + 1  # step 1 sits right of where an unrated step 0 would be
