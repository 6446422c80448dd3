"""The 3D viewer's window on the database, and its start/stop with the app.

:class:`DbViewerFeed` implements :class:`gaitloop.viz.feed.ViewerFeed`: each call opens one
short read-only session, turns rows into domain objects (:class:`~gaitloop.viz.feed.TrialView`)
and closes it, so the viewer (``gaitloop.viz``) never holds a session or imports the database.
It is called from the viewer's worker thread, never from the API's event loop.
"""

from __future__ import annotations

import logging
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.accounts.sign_in import session_user
from gaitloop.db.engine import read_only
from gaitloop.db.models import ModelVersion, Recording, StudySession, Subject, Trial, TrialStep
from gaitloop.db.rows import existing
from gaitloop.formats.feature_json import mean_matrix
from gaitloop.runtime.virtual_device import virtual_body
from gaitloop.trials.actions import current_step
from gaitloop.trials.recommenders import load_model
from gaitloop.viz.feed import TrialSummary, TrialView
from gaitloop.viz.viewer import TrialViewer

log = logging.getLogger("gaitloop.viewer")

# Who may watch live trials in the viewer: the roles that may read a trial (GET /trials/{id}).
WATCH_ROLES = frozenset({"clinician", "therapist", "researcher"})

__all__ = ["WATCH_ROLES", "DbViewerFeed", "start_viewer", "stop_viewer"]


class DbViewerFeed:
    """Trials for the viewer, read through ``factory`` (a sessionmaker)."""

    def __init__(self, factory: sessionmaker[Session], limit: int = 20) -> None:
        self.factory = factory
        self.limit = limit

    def live_trials(self) -> list[TrialSummary]:
        q = (
            select(Trial.id, Subject.code)
            .join(StudySession, StudySession.id == Trial.session_id)
            .join(Subject, Subject.id == StudySession.subject_id)
            .where(Trial.state == "running")
            .order_by(Trial.id.desc())
            .limit(self.limit)
        )
        with read_only(self.factory) as session:
            return [TrialSummary(int(tid), f"Trial {tid} · {code}") for tid, code in
                    session.execute(q)]

    def may_watch(self, session_token: str | None) -> bool:
        """True for an open session of an active user whose role may read trials."""

        if not session_token:
            return False
        with read_only(self.factory) as session:
            found = session_user(session, session_token)
        return found is not None and found[1].role in WATCH_ROLES

    def trial(self, trial_id: int) -> TrialView | None:

        with read_only(self.factory) as session:
            trial = session.get(Trial, trial_id)
            if trial is None:
                return None
            subject = existing(session, Subject,
                               existing(session, StudySession, trial.session_id).subject_id)
            step = current_step(session, trial_id)
            model, version = None, None
            if trial.model_id is not None:
                row = session.get(ModelVersion, trial.model_id)
                if row is not None:
                    version = row.version
                    try:
                        model = load_model(row)
                    except ValueError:  # a version without parameters
                        model = None
            stored = session.scalar(
                select(Recording.features)
                .join(TrialStep, TrialStep.condition_id == Recording.condition_id)
                .where(TrialStep.trial_id == trial_id, Recording.features.is_not(None))
                .order_by(Recording.id.desc())
                .limit(1)
            )
            features = None
            if stored:
                try:
                    features = mean_matrix(stored)
                except (KeyError, ValueError):
                    features = None
            body: Any = None
            if trial.device == "virtual":
                body = virtual_body(subject.code, subject.height_cm, subject.weight_kg,
                                    subject.age_years, subject.sex)
            return TrialView(
                trial_id=trial.id, subject_code=subject.code,
                height_m=float(subject.height_cm) / 100.0, device=trial.device,
                state=trial.state, step_index=step.index,
                settings={k: float(v) for k, v in trial.current_settings.items()},
                model=model, model_version=version, features=features,
                recommendation=dict(step.recommendation) if step.recommendation else None,
                body=body,
            )


def start_viewer(settings: Any, factory: sessionmaker[Session], *, session_cookie: str) -> Any:
    """Start the viewer for the app on a background thread (None if disabled).

    ``session_cookie`` is the name of the app's session cookie: the viewer admits a browser
    only with a valid sign-in (:mod:`gaitloop.viz.access`).

    The app does not wait: viser's import takes ≈ 2 s. If the port is taken (another worker
    serves the viewer), the viewer stands down and logs it; the API is unaffected either way.
    """
    if not settings.viewer_enabled:
        return None

    viewer = TrialViewer(DbViewerFeed(factory), host=settings.host, port=settings.viewer_port,
                         session_cookie=session_cookie)
    viewer.start_background()
    return viewer


def stop_viewer(viewer: Any) -> None:
    if viewer is not None:
        viewer.close()
