"""Training data from the database: every condition of a data-collection session that has a
recording with features and a complete set of four phase ratings by a rater is one sample."""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from gaitloop.core.dataset import Dataset
from gaitloop.core.phases import PHASE_CODES
from gaitloop.core.settings import SETTING_KEYS, as_array
from gaitloop.db.models import Condition, Rating, Recording, StudySession, Subject, User
from gaitloop.errors import DomainError
from gaitloop.formats.feature_json import mean_matrix

__all__ = ["TrainingDataError", "load_training_data"]


class TrainingDataError(DomainError):
    """The training data cannot make a model (no usable samples, unknown sessions, a subject
    without physiological settings)."""


def load_training_data(
    session: Session, session_ids: list[int] | None = None
) -> tuple[Dataset, dict[str, Any]]:
    """The method's Dataset and a snapshot describing exactly what went into it.

    Raises:
        TrainingDataError: no usable samples, unknown sessions, or a subject without
            physiological (IPG) settings.
    """
    q = (
        select(Condition, Recording.features, StudySession, Subject)
        .join(Recording, Recording.condition_id == Condition.id)
        .join(StudySession, StudySession.id == Condition.session_id)
        .join(Subject, Subject.id == StudySession.subject_id)
        .where(StudySession.kind == "data_collection", Recording.features.is_not(None))
        .order_by(Condition.id)
    )
    if session_ids:
        found = set(session.scalars(select(StudySession.id).where(
            StudySession.id.in_(session_ids))))
        missing = sorted(set(session_ids) - found)
        if missing:
            raise TrainingDataError("invalid", f"unknown session id(s): {missing}")
        q = q.where(StudySession.id.in_(session_ids))
    rows = session.execute(q).all()
    if not rows:
        raise TrainingDataError("invalid", "no rated data-collection recordings to train on")
    cond_ids = [c.id for c, *_ in rows]
    ratings: dict[tuple[int, int], dict[str, int]] = defaultdict(dict)
    for cid, rater, phase, value in session.execute(
        select(Rating.condition_id, Rating.rater_id, Rating.phase, Rating.value).where(
            Rating.condition_id.in_(cond_ids))
    ):
        ratings[(cid, rater)][phase] = value
    raters = dict(session.execute(select(User.id, User.username)).all())
    feats, setts, rates, subj, cond, rater_names = [], [], [], [], [], []
    physiological: dict[str, np.ndarray] = {}
    body: dict[str, np.ndarray] = {}  # subject → [height m, mass kg] (the forward IPG estimator)
    sessions_used: set[int] = set()
    for c, features, visit, subject in rows:
        ipg = visit.ipg_settings or subject.physiological_settings
        x = mean_matrix(features or {})  # never None: the query asks for features
        s = as_array({k: c.settings[k] for k in SETTING_KEYS})
        for (cid, rid), by_phase in ratings.items():
            if cid != c.id or len(by_phase) != len(PHASE_CODES):
                continue
            if ipg is None:
                raise TrainingDataError(
                    "invalid", f"subject {subject.code} has no physiological (IPG) settings; set them first")
            physiological[subject.code] = as_array({k: ipg[k] for k in SETTING_KEYS})
            body[subject.code] = np.array([subject.height_cm / 100.0, subject.weight_kg])
            feats.append(x)
            setts.append(s)
            rates.append([by_phase[p] for p in PHASE_CODES])
            subj.append(subject.code)
            cond.append(c.id)
            rater_names.append(raters.get(rid, str(rid)))
            sessions_used.add(visit.id)
    if not feats:
        raise TrainingDataError("invalid", "no condition has all four phases rated by one rater")
    dataset = Dataset(
        features=np.array(feats), settings=np.array(setts), ratings=np.array(rates, dtype=int),
        subject=np.array(subj), condition=np.array(cond), rater=np.array(rater_names),
        physiological=physiological, anthropometrics=body,
    )
    mean_phys = np.mean(np.array(list(physiological.values())), axis=0)
    snapshot = {
        "sessions": sorted(sessions_used),
        "n_samples": len(feats),
        "n_conditions": len(set(cond)),
        "subjects": sorted(physiological),
        "raters": sorted(set(rater_names)),
        "rating_counts": {str(v): int(np.sum(np.array(rates) == v)) for v in (1, 2, 3)},
        "mean_physiological_settings": {
            k: float(v) for k, v in zip(SETTING_KEYS, mean_phys, strict=True)},
    }
    return dataset, snapshot
