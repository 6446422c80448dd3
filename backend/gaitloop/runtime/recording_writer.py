"""The live trials' recording writer: stores a measurement after its step's recommendation has
been pushed, retries, and reports a recording that could not be stored (never drops it quietly)."""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from datetime import timedelta
from typing import Any

from sqlalchemy import exists, insert, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.core.signals import Recording
from gaitloop.db.base import utcnow
from gaitloop.db.models import AuditEntry, Condition, Trial, TrialStep
from gaitloop.db.models import Recording as RecordingRow
from gaitloop.formats.recording_blob import encode_recording
from gaitloop.runtime import audit, events

__all__ = ["PendingRecording", "RecordingWriter", "report_lost_recordings"]

log = logging.getLogger("gaitloop.recordings")

@dataclass(frozen=True)
class PendingRecording:
    """A live trial's measurement whose step's recommendation is committed and pushed, still to
    be stored on the step's condition."""

    trial_id: int
    step_index: int
    condition_id: int
    source: str  # simulator | device
    recording: Recording  # as measured (validated again when stored: power channels)
    features: dict[str, Any]  # feature_store.features_to_json of the same measurement


_INSERT = insert(RecordingRow)  # built once; one per completed measurement
RETRY_DELAYS_S = (0.5, 2.0, 8.0)  # waits before the 2nd, 3rd and 4th attempt


class RecordingWriter:
    """Stores live trials' recordings in the background, one after another, oldest first.

    Encoding (≈ 3 ms of zlib and SHA-256, which release the interpreter lock) and the INSERT of
    the compressed signals run here, after the step's ``recommendation`` event has reached the
    clients, instead of before it. A store that fails is retried (:data:`RETRY_DELAYS_S`); when
    every attempt failed it is reported — logged, an audit entry ``recording.store_failed`` on
    the condition and a ``recording_failed`` event on the trial's stream — never dropped quietly.
    """

    def __init__(self, factory: sessionmaker[Session],
                 retry_delays_s: Sequence[float] = RETRY_DELAYS_S) -> None:
        self.factory = factory
        self.retry_delays_s = tuple(retry_delays_s)
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="gaitloop-recordings")

    def submit(self, pending: PendingRecording) -> Future[bool]:
        """Queue ``pending``; the future is True once stored, False once reported as failed."""
        return self._pool.submit(self._store_or_report, pending)

    def close(self) -> None:
        """Store everything queued, then stop (a shutdown does not drop a measurement)."""
        self._pool.shutdown(wait=True)

    def _store_or_report(self, p: PendingRecording) -> bool:
        attempts = 0
        while True:
            attempts += 1
            try:
                self.store(p)
                return True
            except Exception as exc:  # any failure: retry, then report
                if attempts > len(self.retry_delays_s):
                    log.error("trial %s step %s: recording of condition %s not stored after %d "
                              "attempts: %s", p.trial_id, p.step_index, p.condition_id, attempts,
                              exc, exc_info=exc)
                    self.report_failure(p, exc, attempts)
                    return False
                log.warning("trial %s step %s: storing the recording failed (%s); retrying",
                            p.trial_id, p.step_index, exc)
                time.sleep(self.retry_delays_s[attempts - 1])

    def store(self, p: PendingRecording) -> None:
        """Validate, encode and INSERT the recording in a transaction of its own."""
        enc = encode_recording(p.recording.validated())
        row = {"condition_id": p.condition_id, "source": p.source,
               "sample_rate": enc.sample_rate, "n_samples": enc.n_samples,
               "channels": enc.channels, "data": enc.data, "sha256": enc.sha256,
               "features": p.features}
        try:
            with self.factory.begin() as session:
                session.connection().execute(_INSERT, row)
        except IntegrityError:
            # an earlier attempt may have committed although its answer was lost
            with self.factory() as session:
                stored = session.scalar(select(RecordingRow.sha256).where(
                    RecordingRow.condition_id == p.condition_id))
            if stored != enc.sha256:
                raise

    def report_failure(self, p: PendingRecording, exc: BaseException, attempts: int) -> None:

        reason = f"{type(exc).__name__}: {exc}"[:500]
        try:
            with self.factory.begin() as session:
                audit.record(session, audit.SYSTEM, "recording.store_failed", "condition",
                             p.condition_id, None, {"trial_id": p.trial_id, "step": p.step_index,
                                                    "attempts": attempts, "error": reason})
                events.publish(session, events.trial_stream(p.trial_id), "recording_failed",
                               {"step": p.step_index, "condition_id": p.condition_id,
                                "reason": reason})
        except Exception:  # the database is gone too: the log above is what is left
            log.exception("trial %s step %s: could not report the lost recording",
                          p.trial_id, p.step_index)


def report_lost_recordings(factory: sessionmaker[Session], grace_s: float = 300.0) -> int:
    """Report measurements whose recommendation was committed but whose recording never was
    (the process stopped in between): steps of running trials with a recommendation, measured
    more than ``grace_s`` ago, whose condition has no recording and no report yet. Each gets the
    audit entry and event a failed store gets. Returns how many were reported.
    """

    cutoff = utcnow() - timedelta(seconds=grace_s)
    reported = select(AuditEntry.entity_id).where(
        AuditEntry.entity == "condition",
        AuditEntry.action.in_(("recording.store_failed", "recording.lost")))
    q = (select(TrialStep.trial_id, TrialStep.index, TrialStep.condition_id)
         .join(Trial, Trial.id == TrialStep.trial_id)
         .join(Condition, Condition.id == TrialStep.condition_id)
         .where(Trial.state == "running", TrialStep.recommendation.is_not(None),
                Condition.ended_at < cutoff,
                ~exists().where(RecordingRow.condition_id == TrialStep.condition_id)))
    with factory.begin() as session:
        rows = session.execute(q).all()
        done = {int(e) for e in session.scalars(reported) if e is not None} if rows else set()
        lost = [r for r in rows if r.condition_id not in done]
        for trial_id, index, condition_id in lost:
            log.error("trial %s step %s: the recording of condition %s was never stored (the "
                      "process stopped after the recommendation)", trial_id, index, condition_id)
            audit.record(session, audit.SYSTEM, "recording.lost", "condition", condition_id,
                         None, {"trial_id": trial_id, "step": index})
            events.publish(session, events.trial_stream(trial_id), "recording_failed",
                           {"step": index, "condition_id": condition_id,
                            "reason": "the server stopped before the recording was stored"})
    return len(lost)
