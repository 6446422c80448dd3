"""One Table VII: simulated trials stored as the clinic stores trials give, through the study
tables (``study_table7``), exactly the row that ``simulate trials`` reports for them (SQLite, and
PostgreSQL when configured)."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import numpy as np
import pytest
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.core.settings import SETTING_KEYS
from gaitloop.core.trials import ROW_KEYS
from gaitloop.db.models import StudySession, Subject, Trial, TrialStep
from gaitloop.exports.study_tables import study_table7
from gaitloop.sim.baselines import HeuristicRecommender, OracleRecommender
from gaitloop.sim.protocols import SCENARIOS
from gaitloop.sim.subjects import sample_subjects
from gaitloop.sim.therapist import VirtualTherapist, sample_raters
from gaitloop.sim.trials import TrialResult, oracle_target, run_trial, summarise

T0 = datetime(2026, 3, 1, 9, 0, tzinfo=UTC)
GT_KEYS = {"improved_gt", "not_degraded_gt", "ground_truth", "agreement"}


def _simulated() -> list[TrialResult]:
    """Two subjects × three scenarios × two strategies, short trials (cap 5)."""
    rng = np.random.default_rng(23)
    therapist = VirtualTherapist(sample_raters(1, rng)[0], rng)
    makers = {"heuristic": lambda s: HeuristicRecommender(),
              "oracle": lambda s: OracleRecommender(oracle_target(s))}
    out = []
    for j, s in enumerate(sample_subjects(2, 23, prefix="T")):
        for sc in SCENARIOS[:3]:
            for make in makers.values():
                out.append(run_trial(s, sc, make(s), therapist, seed=1000 * j + sc.number, cap=5))
    return out


def _settings(u: np.ndarray) -> dict[str, float]:
    return {k: float(v) for k, v in zip(SETTING_KEYS, u, strict=True)}


def _store(factory: sessionmaker[Session], trials: list[TrialResult]) -> None:
    """Store the trials as the trial engine does: one finished closed-loop visit per trial,
    a step per measurement with its ratings sum, answer, stop, physiological mark and the
    applied change."""
    with factory.begin() as db:
        subjects: dict[str, int] = {}
        for n, t in enumerate(trials):
            if t.subject not in subjects:
                row = Subject(code=t.subject, height_cm=170.0, weight_kg=70.0, age_years=40,
                              sex="female")
                db.add(row)
                db.flush()
                subjects[t.subject] = row.id
            visit = StudySession(subject_id=subjects[t.subject], kind="closed_loop",
                                 status="finished", source="simulator",
                                 started_at=T0 + timedelta(hours=n))
            db.add(visit)
            db.flush()
            first = _settings(t.steps[0].settings)
            trial = Trial(session_id=visit.id, strategy=t.recommender, device="virtual",
                          scenario=t.scenario, state="finished", initial_settings=first,
                          current_settings=_settings(t.steps[-1].settings), locked=[],
                          started_at=visit.started_at)
            db.add(trial)
            db.flush()
            for a, b in zip(t.steps, [*t.steps[1:], None], strict=True):
                step = TrialStep(trial_id=trial.id, index=a.index, strategy=t.recommender,
                                 ratings_sum=int(np.sum(a.ratings)), response=a.response,
                                 algorithm_stop=a.stop, therapist_physiological=a.physiological)
                if b is not None:
                    key = a.setting
                    step.applied_settings = _settings(b.settings)
                    step.applied_change = {"source": "recommendation", "changes": {
                        key: {"from": float(a.settings[SETTING_KEYS.index(key)]),
                              "to": float(b.settings[SETTING_KEYS.index(key)])}}}
                db.add(step)


def _row(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in GT_KEYS}


def test_simulator_summary_and_study_tables_give_the_same_table_vii(
        db_session_factory: sessionmaker[Session]) -> None:
    trials = _simulated()
    assert {t.recommender for t in trials} == {"heuristic", "oracle"}
    assert any(t.reached_at is not None for t in trials)
    assert any(t.reached_at is None for t in trials)  # both sides of "reached" are exercised
    _store(db_session_factory, trials)
    with db_session_factory() as db:
        t7 = study_table7(db)

    assert t7["n_trials"] == len(trials) and t7["skipped"] == 0
    sim = summarise(trials)
    assert set(sim) - GT_KEYS == set(ROW_KEYS)
    assert t7["all"]["overall"] == pytest.approx(_row(sim))
    for code in {t.subject for t in trials}:
        mine = [t for t in trials if t.subject == code]
        assert t7["all"]["subjects"][code] == pytest.approx(_row(summarise(mine)))
    for name in ("heuristic", "oracle"):
        mine = [t for t in trials if t.recommender == name]
        assert t7["strategies"][name]["overall"] == pytest.approx(_row(summarise(mine)))
