"""The service gives forward trials their history: settings, ratings, features of the earlier
steps, read back from a real database; and the stored subject's height and weight, in the
training data and in a live trial's step context."""

from __future__ import annotations

import numpy as np

from gaitloop.core.control import step_recommendation
from gaitloop.core.features import FEATURE_NAMES
from gaitloop.core.phases import PHASES
from gaitloop.core.settings import SETTINGS, as_dict, denormalise
from gaitloop.db.models import (
    Condition,
    ModelVersion,
    Rating,
    Recording,
    StudySession,
    Subject,
    Trial,
    TrialStep,
    User,
)
from gaitloop.learning.datasets import load_training_data
from gaitloop.trials import recommenders
from gaitloop.trials.recommenders import trial_history


def _features(v: float) -> dict:
    return {"mean": {p.value: {n: v + i for i, n in enumerate(FEATURE_NAMES)} for p in PHASES}}


def test_trial_history_reads_settings_ratings_and_features(db_session) -> None:
    s = db_session
    raters = [User(username=f"r{i}", role="therapist", password_hash="x") for i in range(2)]
    subj = Subject(code="H-1", height_cm=175.0, weight_kg=70.0, age_years=40)
    s.add_all([*raters, subj])
    s.flush()
    sess = StudySession(subject_id=subj.id, kind="closed_loop")
    s.add(sess)
    s.flush()
    u0, u1 = np.linspace(0.3, 0.5, 7), np.linspace(0.35, 0.55, 7)
    p0, p1 = (np.array([sp.snap(x) for sp, x in zip(SETTINGS, denormalise(u), strict=True)])
              for u in (u0, u1))
    trial = Trial(session_id=sess.id, device="virtual", initial_settings=as_dict(p0),
                  current_settings=as_dict(p1))
    s.add(trial)
    s.flush()
    steps = []
    for i, (p, base) in enumerate(((p0, 1.0), (p1, 2.0))):
        c = Condition(session_id=sess.id, index=i, settings=as_dict(p))
        s.add(c)
        s.flush()
        steps.append(TrialStep(trial_id=trial.id, index=i, condition_id=c.id))
        s.add(Recording(condition_id=c.id, source="simulator", sample_rate=100.0, n_samples=0,
                        channels=[], data=b"", sha256="0" * 64, features=_features(base)))
        for j, ph in enumerate(PHASES):
            for r, rater in enumerate(raters):
                s.add(Rating(condition_id=c.id, rater_id=rater.id, phase=ph.value,
                             value=1 + (i + j + r) % 3 if i == 0 else 3))
    s.add_all(steps)
    s.flush()
    now, history = trial_history(s, trial, steps[1])
    assert now.tolist() == [3, 3, 3, 3]
    assert len(history) == 1
    v = history[0]
    assert np.allclose(v.settings, p0)
    # median over the two raters of (1 + (j + r) % 3), r = 0, 1
    assert v.ratings.tolist() == [int(np.median([1 + j % 3, 1 + (j + 1) % 3])) for j in range(4)]
    assert v.features.shape == (4, 12) and v.features[0, 0] == 1.0 and v.features[3, 11] == 12.0
    first_now, none = trial_history(s, trial, steps[0])
    assert none == () and first_now is not None


def _settings(u: float) -> dict:
    return as_dict(np.array([sp.snap(x) for sp, x in zip(SETTINGS, denormalise(np.full(7, u)),
                                                          strict=True)]))


def _subject(s, code: str) -> Subject:
    subj = Subject(code=code, height_cm=181.0, weight_kg=77.5, age_years=40,
                   physiological_settings=_settings(0.5))
    s.add(subj)
    s.flush()
    return subj


def test_training_data_carry_the_stored_height_and_weight(db_session) -> None:
    s = db_session
    rater = User(username="rb", role="therapist", password_hash="x")
    s.add(rater)
    subj = _subject(s, "B-1")
    sess = StudySession(subject_id=subj.id, kind="data_collection")
    s.add(sess)
    s.flush()
    c = Condition(session_id=sess.id, index=0, settings=_settings(0.4))
    s.add(c)
    s.flush()
    s.add(Recording(condition_id=c.id, source="simulator", sample_rate=100.0, n_samples=0,
                    channels=[], data=b"", sha256="0" * 64, features=_features(1.0)))
    s.add_all([Rating(condition_id=c.id, rater_id=rater.id, phase=p.value, value=2) for p in PHASES])
    s.flush()
    ds, _ = load_training_data(s)
    assert np.allclose(ds.anthropometrics["B-1"], [1.81, 77.5])
    assert np.allclose(ds.anthropometrics_of_rows(), [[1.81, 77.5]])


def test_a_trial_recommendation_gets_the_stored_height_and_weight(db_session, monkeypatch) -> None:
    s = db_session
    subj = _subject(s, "B-2")
    sess = StudySession(subject_id=subj.id, kind="closed_loop")
    mv = ModelVersion(version=9901, status="ready", strategy="forward")
    s.add_all([sess, mv])
    s.flush()
    trial = Trial(session_id=sess.id, model_id=mv.id, strategy="forward", device="virtual",
                  initial_settings=_settings(0.4), current_settings=_settings(0.4))
    s.add(trial)
    s.flush()
    s.add(TrialStep(trial_id=trial.id, index=0))
    s.flush()
    ctx = recommenders.trial_context(s, trial.id)
    assert (ctx.height_cm, ctx.weight_kg) == (181.0, 77.5)
    seen = []

    class Spy:
        name = "forward"

        def recommend(self, c):
            seen.append(c)
            return step_recommendation(c, None, 0, strategy=self.name)

    monkeypatch.setattr(recommenders, "recommender_for", lambda *a, **k: Spy())
    recommenders.recommend(s, ctx, np.ones((4, 12)))
    assert len(seen) == 1
    assert abs(seen[0].height_m - 1.81) < 1e-12 and seen[0].mass_kg == 77.5
