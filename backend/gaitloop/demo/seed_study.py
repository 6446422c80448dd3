"""The demo study: a simulated data collection (paper Table VIII) stored like a real one, and a
model trained and activated from it. What ``make run`` seeds on first start.

Each demo subject's virtual body is :func:`gaitloop.runtime.virtual_device.virtual_body` of its
code, so later virtual trials walk the same (hidden) physiology the demo data came from. Two
virtual therapists rate every walk; they are stored as inactive therapist accounts (nobody can
sign in as them) so that ratings keep a rater. Recordings are stored at 100 Hz (the method's
minimum rate) to keep the demo database small (~10 MB per subject).
"""

from __future__ import annotations

import secrets
from collections.abc import Callable
from datetime import timedelta

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.accounts.users import hash_password
from gaitloop.core.features import extract_features
from gaitloop.core.phases import PHASES
from gaitloop.core.protocol import TRANSIENT_S, WALK_S
from gaitloop.core.settings import FIXED_DEFAULTS, SETTING_KEYS
from gaitloop.db.base import utcnow
from gaitloop.db.models import Condition, Rating, Recording, StudySession, Subject, User
from gaitloop.formats.feature_json import features_to_json
from gaitloop.formats.recording_blob import encode_recording
from gaitloop.learning.training import train_and_store
from gaitloop.runtime import audit
from gaitloop.runtime.virtual_device import body_seed, virtual_body
from gaitloop.sim.physiology import ipg_settings
from gaitloop.sim.plant import PlantConfig
from gaitloop.sim.study import simulate_subject
from gaitloop.sim.therapist import VirtualTherapist, sample_raters
from gaitloop.study.protocol_plans import deviation_label, plan_table8

__all__ = ["DEMO_PREFIX", "seed_demo_study"]

DEMO_PREFIX = "D"
Progress = Callable[[float, str], None]


def _rater_users(session: Session, names: list[str]) -> dict[str, int]:
    ids = {}
    for name in names:
        username = f"virtual-{name.lower()}"
        user = session.scalar(select(User).where(User.username == username))
        if user is None:
            user = User(username=username, role="therapist", active=False,
                        display_name=f"Virtual therapist {name}",
                        password_hash=hash_password(secrets.token_urlsafe(24)))
            session.add(user)
            session.flush()
        ids[name] = user.id
    return ids


def _settings_dict(u: np.ndarray) -> dict[str, float]:
    return {k: float(v) for k, v in zip(SETTING_KEYS, u, strict=True)}


def seed_demo_study(
    factory: sessionmaker[Session],
    n_subjects: int = 6,
    seed: int = 2020,
    *,
    progress: Progress | None = None,
    train: bool = True,
    sample_rate: float = 100.0,
) -> dict[str, int | None]:
    """Fill an empty database with a simulated study; train and activate a model.

    Returns counts (subjects, conditions, ratings) and the model version (None if not trained).
    Refuses (ValueError) when the database already has subjects.
    """

    report = progress or (lambda f, m: None)
    with factory() as session:
        if session.scalar(select(func.count(Subject.id))):
            raise ValueError("the database has subjects already; the demo seeds only an empty one")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 11]))
    profiles = sample_raters(2, rng)
    therapists = [VirtualTherapist(p, np.random.default_rng(rng.integers(2**63))) for p in profiles]
    config = PlantConfig(sample_rate=sample_rate)
    counts = {"subjects": 0, "conditions": 0, "ratings": 0}
    today = utcnow().replace(hour=0, minute=0, second=0, microsecond=0)
    for i in range(n_subjects):
        code = f"{DEMO_PREFIX}-{i + 1:02d}"
        body = virtual_body(code)
        report(0.85 * i / n_subjects, f"simulating subject {code} ({i + 1}/{n_subjects})")
        walks = simulate_subject(body, therapists, seed=body_seed(code) % 2**32 ^ seed,
                                 keep_recordings=True, config=config)
        ipg = _settings_dict(ipg_settings(body))
        with factory.begin() as session:
            raters = _rater_users(session, [t.name for t in profiles])
            public = body.public()
            subject = Subject(code=code, height_cm=round(public["height_m"] * 100, 1),
                              weight_kg=public["mass_kg"], age_years=public["age"],
                              sex=public["sex"], physiological_settings=ipg)
            session.add(subject)
            session.flush()
            # one visit per subject on consecutive days up to today, its walks back to back
            # (the paper's timing), so each session starts before it ends
            start = today - timedelta(days=n_subjects - i) + timedelta(hours=9)
            planned = plan_table8(ipg, subject.weight_kg)  # as the therapist's view plans them
            visit = StudySession(subject_id=subject.id, kind="data_collection", status="finished",
                                 protocol="table8", ipg_settings=ipg,
                                 fixed_settings=dict(FIXED_DEFAULTS), source="simulator",
                                 hardware_notes="virtual Lokomat (gaitloop.sim)",
                                 started_at=start,
                                 ended_at=start + timedelta(seconds=len(walks) * WALK_S))
            session.add(visit)
            session.flush()
            for k, walk in enumerate(walks):
                plan = planned[walk.index - 1]
                began = start + timedelta(seconds=k * WALK_S)
                cond = Condition(session_id=visit.id, index=walk.index,
                                 settings={**_settings_dict(walk.settings), **FIXED_DEFAULTS},
                                 protocol_set=walk.index,
                                 label=deviation_label(plan.number, plan.deviation),
                                 plan={**plan.plan_json(),
                                       "ground_truth_index": float(walk.ground_truth),
                                       "lgps_deg": float(walk.lgps_deg)},
                                 created_at=began, started_at=began,
                                 steady_at=began + timedelta(seconds=TRANSIENT_S),
                                 ended_at=began + timedelta(seconds=WALK_S))
                session.add(cond)
                session.flush()
                assert walk.recording is not None  # simulate_subject(keep_recordings=True)
                enc = encode_recording(walk.recording)
                fs = extract_features(walk.recording, skip_s=TRANSIENT_S)  # as for an upload
                session.add(Recording(condition_id=cond.id, source="simulator",
                                      sample_rate=enc.sample_rate, n_samples=enc.n_samples,
                                      channels=enc.channels, data=enc.data, sha256=enc.sha256,
                                      features=features_to_json(fs, TRANSIENT_S)))
                for rater, values in walk.ratings.items():
                    for phase, v in zip(PHASES, values, strict=True):
                        session.add(Rating(condition_id=cond.id, rater_id=raters[rater],
                                           phase=phase.value, value=int(v)))
                        counts["ratings"] += 1
                counts["conditions"] += 1
            audit.record(session, "demo", "demo.seed_subject", "subject", subject.id, None,
                         {"code": code, "conditions": len(walks)})
        counts["subjects"] += 1
    version = None
    if train:

        # the forward strategy's ensemble resamples subjects: only with enough of them
        params = {"strategy": "forward" if n_subjects >= 2 else "paper"}
        row = train_and_store(factory, params, lambda f, m="": report(0.85 + 0.15 * f, m),
                              activate=True)
        version = row.version
    report(1.0, "demo study ready")
    return {**counts, "model_version": version}
