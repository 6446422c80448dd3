"""The service gives forward trials their history (issue 9): settings, ratings, features of the
earlier steps, read back from a real database."""

from __future__ import annotations

import numpy as np

from gaitloop.core.features import FEATURE_NAMES
from gaitloop.core.phases import PHASES
from gaitloop.core.settings import as_dict
from gaitloop.db.models import (
    Condition,
    Rating,
    Recording,
    StudySession,
    Subject,
    Trial,
    TrialStep,
    User,
)
from gaitloop.services.recommenders import trial_history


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
    from gaitloop.core.settings import SETTINGS, denormalise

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
