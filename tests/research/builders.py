"""A small, seeded study stored in the database the way the app stores one: subjects, a
data-collection session per subject rated by two therapists (features from
``gaitloop.core.synthetic``, short synthetic signals), a trained and active model, and finished
closed-loop trials (two strategies) whose steps carry recommendations, ✓/✗/? answers, applied
changes and ratings sums. Fast (well under a second plus one model fit)."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from typing import Any

import numpy as np
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.core.control import StepContext
from gaitloop.core.features import FEATURE_NAMES
from gaitloop.core.phases import PHASES
from gaitloop.core.settings import FIXED_DEFAULTS, SETTING_KEYS, as_array
from gaitloop.core.signals import JOINTS, SIDES, Recording, channel_name
from gaitloop.core.synthetic import synthetic_study
from gaitloop.db.models import (
    Condition,
    Rating,
    StudySession,
    Subject,
    Trial,
    TrialStep,
    User,
)
from gaitloop.db.models import Recording as RecordingRow
from gaitloop.exports.study_tables import clean_json
from gaitloop.formats.recording_blob import encode_recording
from gaitloop.trials.recommenders import recommendation_dict, recommender_for

T0 = datetime(2026, 3, 1, 9, 0, tzinfo=UTC)
PHASE_CODES = [p.value for p in PHASES]


def _features_json(x: np.ndarray) -> dict[str, Any]:
    m = {p: {f: float(x[i, j]) for j, f in enumerate(FEATURE_NAMES)}
         for i, p in enumerate(PHASE_CODES)}
    return {"names": list(FEATURE_NAMES), "phases": PHASE_CODES, "mean": m,
            "per_leg": {"left": m, "right": m}, "n_cycles": {"left": 2, "right": 2},
            "skip_s": 0.0}


def _signals(seed: int, seconds: float = 1.0, rate: float = 100.0) -> Recording:
    rng = np.random.default_rng(seed)
    n = int(seconds * rate)
    t = np.arange(n) / rate
    ch = {"gait_index": np.mod(t * 50.0, 100.0)}
    for side in SIDES:
        for joint in JOINTS:
            ang = 0.4 * np.sin(2 * np.pi * t / 2.0) + 0.01 * rng.standard_normal(n)
            tor = 5.0 * np.cos(2 * np.pi * t / 2.0) + 0.1 * rng.standard_normal(n)
            ch[channel_name(joint, "angle", side)] = ang
            ch[channel_name(joint, "torque", side)] = tor
            ch[channel_name(joint, "power", side)] = tor * np.gradient(ang, t)
    return Recording(rate, ch)


def _user(db: Session, name: str, role: str) -> int:
    u = User(username=name, role=role, password_hash="!", active=False, display_name=name)
    db.add(u)
    db.flush()
    return u.id


def _recording(db: Session, cond: Condition, x: np.ndarray, seed: int) -> None:
    enc = encode_recording(_signals(seed))
    db.add(RecordingRow(condition_id=cond.id, source="simulator", sample_rate=enc.sample_rate,
                        n_samples=enc.n_samples, channels=enc.channels, data=enc.data,
                        sha256=enc.sha256, features=_features_json(x)))


def build_study(factory: sessionmaker[Session], n_subjects: int = 3, seed: int = 7,
                trials_per_subject: int = 2) -> dict[str, Any]:
    """Store the study; return ids and what was stored (for assertions)."""
    from gaitloop.learning.training import train_and_store

    data = synthetic_study(n_subjects, raters=2, seed=seed)
    rng = np.random.default_rng(seed)
    info: dict[str, Any] = {"subjects": [], "conditions": {}, "trials": []}
    with factory.begin() as db:
        raters = {"R1": _user(db, "alice-therapist", "therapist"),
                  "R2": _user(db, "bob-therapist", "therapist")}
        clinician = _user(db, "carol-clinician", "clinician")
        info["users"] = {**raters, "clinician": clinician}
        for s_i, code in enumerate(sorted(str(c) for c in set(data.subject))):
            ipg = {k: float(v) for k, v in zip(SETTING_KEYS, data.physiological[code], strict=True)}
            subj = Subject(code=code, height_cm=170.0 + s_i, weight_kg=60.5 + 3 * s_i,
                           age_years=30 + s_i, sex=("female", "male")[s_i % 2],
                           physiological_settings=ipg)
            db.add(subj)
            db.flush()
            info["subjects"].append(code)
            visit = StudySession(subject_id=subj.id, kind="data_collection", status="finished",
                                 protocol="table8", ipg_settings=ipg,
                                 fixed_settings=dict(FIXED_DEFAULTS), source="simulator",
                                 operator_id=clinician, started_at=T0 + timedelta(days=s_i),
                                 ended_at=T0 + timedelta(days=s_i, hours=1))
            db.add(visit)
            db.flush()
            mask = data.subject == code
            for c in sorted(set(data.condition[mask])):
                rows = np.flatnonzero(mask & (data.condition == c))
                cond = Condition(session_id=visit.id, index=int(c),
                                 settings={**{k: float(v) for k, v in zip(
                                     SETTING_KEYS, data.settings[rows[0]], strict=True)},
                                     **FIXED_DEFAULTS},
                                 protocol_set=int(c), label="table8")
                db.add(cond)
                db.flush()
                _recording(db, cond, data.features[rows[0]], seed * 1000 + cond.id)
                for r in rows:
                    for p, v in zip(PHASE_CODES, data.ratings[r], strict=True):
                        db.add(Rating(condition_id=cond.id, rater_id=raters[str(data.rater[r])],
                                      phase=p, value=int(v)))
                info["conditions"][(code, int(c))] = cond.id
    model = train_and_store(factory, {"levels": 2}, lambda f, m="": None, activate=True)
    info["model_id"], info["model_version"] = model.id, model.version
    answers = ["agree", "agree", "disagree", "unsure", None]
    with factory.begin() as db:
        from gaitloop.db.models import ModelVersion

        row = db.get(ModelVersion, model.id)
        for s_i, code in enumerate(info["subjects"]):
            subj = db.query(Subject).filter_by(code=code).one()
            mask = data.subject == code
            for t_i in range(trials_per_subject):
                strategy = ("paper", "random")[t_i % 2]
                rec_fn = recommender_for(row, strategy, seed=seed + t_i)
                visit = StudySession(subject_id=subj.id, kind="closed_loop", status="finished",
                                     fixed_settings=dict(FIXED_DEFAULTS), source="simulator",
                                     operator_id=clinician,
                                     started_at=T0 + timedelta(days=10 + s_i, hours=t_i))
                db.add(visit)
                db.flush()
                n_steps = int(rng.integers(3, 6))
                picks = rng.choice(np.flatnonzero(mask), n_steps, replace=False)
                settings = {k: float(v) for k, v in zip(SETTING_KEYS, data.settings[picks[0]],
                                                       strict=True)}
                trial = Trial(session_id=visit.id, model_id=row.id, strategy=strategy,
                              device="virtual", scenario=1 + (s_i + t_i) % 10, state="finished",
                              initial_settings=dict(settings), current_settings=dict(settings),
                              locked=[], started_at=visit.started_at,
                              finished_at=visit.started_at + timedelta(minutes=30),
                              created_by_id=clinician)
                db.add(trial)
                db.flush()
                for k, p in enumerate(picks):
                    cond = Condition(session_id=visit.id, index=k,
                                     settings={**settings, **FIXED_DEFAULTS},
                                     label="initial" if k == 0 else f"after step {k - 1}")
                    db.add(cond)
                    db.flush()
                    _recording(db, cond, data.features[p], seed * 7919 + cond.id)
                    for ph, v in zip(PHASE_CODES, data.ratings[p], strict=True):
                        db.add(Rating(condition_id=cond.id, rater_id=raters["R1"], phase=ph,
                                      value=int(v)))
                    rec = rec_fn.recommend(StepContext(
                        features=data.features[p], settings=as_array(settings),
                        locked=frozenset(), bounds=None, step_index=k))
                    rec_d = clean_json(recommendation_dict(rec, row.version))  # no NaN in JSON
                    last = k == n_steps - 1
                    step = TrialStep(trial_id=trial.id, index=k, condition_id=cond.id,
                                     model_id=row.id, strategy=strategy, recommendation=rec_d,
                                     algorithm_stop=bool(rec.stop),
                                     ratings_sum=int(data.ratings[p].sum()),
                                     therapist_physiological=last and t_i == 0)
                    ans = answers[(k + s_i + t_i) % len(answers)]
                    if ans:
                        step.response = ans
                        step.response_user_id = raters["R2"] if k % 2 else clinician
                        step.response_client_id = f"c-{trial.id}-{k}"
                        step.response_at = visit.started_at + timedelta(minutes=k)
                    if not last:
                        new = dict(settings)
                        key = rec_d["setting"] if not rec.stop and rec_d["setting"] else "speed"
                        new[key] = (float(rec_d["proposed"][key]) if key == rec_d["setting"]
                                    else round(settings["speed"] + 0.1, 6))
                        step.applied_settings = new
                        step.applied_change = {"source": "recommendation",
                                               "changes": {key: {"from": settings[key],
                                                                 "to": new[key]}}}
                        step.applied_at = visit.started_at + timedelta(minutes=k, seconds=30)
                        settings = new
                    db.add(step)
                trial.current_settings = dict(settings)
                info["trials"].append(trial.id)
    return info
