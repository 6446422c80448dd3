"""A virtual patient for data-collection sessions: the virtual Lokomat walks the subject at the
condition the therapist is rating, streams live joint angles to the session's event stream and,
after the transient and the rated walk (15 s + 60 s, paper Appendix), stores the recording with
its features on that condition — the same data a device upload would give.

One walker per session, in the process that started it (embedded deployments have one process;
in multi-worker deployments the therapist's requests for a session must reach one worker, as for
external trials). A walker stops by itself after ``idle_s`` without being retargeted.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.core.features import extract_features
from gaitloop.core.settings import as_array
from gaitloop.core.signals import Recording, RecordingError
from gaitloop.db.base import utcnow
from gaitloop.db.engine import read_only
from gaitloop.db.hooks import on_commit
from gaitloop.db.models import Condition, StudySession, Subject
from gaitloop.db.models import Recording as RecordingRow
from gaitloop.db.rows import existing
from gaitloop.errors import DomainError
from gaitloop.formats.feature_json import features_to_json
from gaitloop.formats.recording_blob import encode_recording
from gaitloop.runtime import audit, events
from gaitloop.runtime.audit import Actor
from gaitloop.runtime.plot_feed import PlotFeed
from gaitloop.runtime.virtual_device import VirtualDevice, body_seed, virtual_body

log = logging.getLogger("gaitloop.walker")

__all__ = [
    "SessionWalkers", "WalkerConfig", "require_session", "session_stream", "start_walk",
    "stop_walk", "walk_state",
]


def session_stream(session_id: int) -> str:
    return f"session:{session_id}"


@dataclass(frozen=True)
class WalkerConfig:
    transient_s: float = 15.0
    rated_s: float = 60.0
    plot_hz: float = 25.0
    plot_min_interval_s: float = 0.1  # wall time between two live-plot events of one session
    idle_s: float = 900.0


@dataclass
class _Walk:
    session_id: int
    condition_id: int
    device: VirtualDevice
    target: dict | None = None  # (condition_id, settings) waiting to be walked
    chunks: list[dict[str, np.ndarray]] = field(default_factory=list)
    n: int = 0
    recording_due: bool = True
    last_touch: float = field(default_factory=time.monotonic)
    stop: bool = False
    plot: PlotFeed | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)


class SessionWalkers:
    def __init__(self, factory: sessionmaker[Session], config: WalkerConfig | None = None) -> None:
        self.factory = factory
        self.config = config or WalkerConfig()
        self._walks: dict[int, _Walk] = {}
        self._lock = threading.Lock()

    def walking(self, session_id: int) -> int | None:
        with self._lock:
            w = self._walks.get(session_id)
        return None if w is None else w.condition_id

    def walk(self, session_id: int, condition_id: int, speedup: float) -> None:
        """Walk ``condition_id`` of the session now (start the walker or retarget it)."""

        with read_only(self.factory) as s:
            cond = existing(s, Condition, condition_id)
            visit = existing(s, StudySession, session_id)
            subject = existing(s, Subject, visit.subject_id)
            settings = as_array({k: cond.settings[k] for k in cond.settings
                                 if k not in ("guidance_force", "pelvic")})
            has_recording = s.scalar(select(RecordingRow.id).where(
                RecordingRow.condition_id == condition_id)) is not None
            body = virtual_body(subject.code, subject.height_cm, subject.weight_kg,
                                subject.age_years, subject.sex)
        with self._lock:
            w = self._walks.get(session_id)
            if w is not None:
                with w.lock:
                    w.target = {"condition_id": condition_id, "settings": settings,
                                "record": not has_recording}
                    w.last_touch = time.monotonic()
                return
            holder: dict[str, _Walk] = {}
            device = VirtualDevice(
                body, settings, seed=body_seed(f"session-{session_id}"),
                sink=lambda ch, fs: self._samples(holder["w"], ch, fs),
                poll=lambda: self._poll(holder["w"]), speedup=speedup,
            )
            w = _Walk(session_id, condition_id, device, recording_due=not has_recording)
            holder["w"] = w
            self._walks[session_id] = w
        device.start()

    def stop(self, session_id: int) -> None:
        with self._lock:
            w = self._walks.pop(session_id, None)
        if w is not None:
            w.stop = True
            w.device.stop(wait=True)

    def close(self) -> None:
        for sid in list(self._walks):
            self.stop(sid)

    # --- device thread -------------------------------------------------------------------------
    def _poll(self, w: _Walk) -> tuple[np.ndarray | None, bool]:
        with w.lock:
            if w.stop or time.monotonic() - w.last_touch > self.config.idle_s:
                with self._lock:
                    if self._walks.get(w.session_id) is w:
                        del self._walks[w.session_id]
                return None, True
            target, w.target = w.target, None
            if target is None:
                return None, False
            w.condition_id = target["condition_id"]
            w.chunks, w.n, w.recording_due = [], 0, target["record"]
            return target["settings"], False

    def _samples(self, w: _Walk, ch: dict[str, np.ndarray], fs: float) -> None:
        needed = (self.config.transient_s + self.config.rated_s) * fs
        recording = None
        with w.lock:
            condition_id = w.condition_id
            if w.recording_due:
                w.chunks.append({k: np.asarray(v, dtype=float) for k, v in ch.items()})
                w.n += len(ch["gait_index"])
                if w.n >= needed:
                    recording = Recording(fs, {k: np.concatenate([c[k] for c in w.chunks])
                                               for k in w.chunks[0]})
                    w.chunks, w.n, w.recording_due = [], 0, False
            progress = None if not w.recording_due and recording is None else min(1.0, w.n / needed)
            if w.plot is None:
                w.plot = PlotFeed(self.config.plot_hz, self.config.plot_min_interval_s)
            payload = w.plot.push(ch, fs, condition_id=condition_id,
                                  recording=progress is not None,
                                  progress=None if progress is None else round(progress, 3))
        if payload is not None:
            events.publish_ephemeral(session_stream(w.session_id), "measurement", payload)
        if recording is not None:
            self._store(w.session_id, condition_id, recording)

    def _store(self, session_id: int, condition_id: int, recording: Recording) -> None:
        try:
            rec = recording.validated()
            fs = extract_features(rec, skip_s=self.config.transient_s)
        except RecordingError as exc:
            log.warning("session %s condition %s: unusable walk (%s)", session_id, condition_id,
                        exc)
            return
        enc = encode_recording(rec)  # outside the transaction (SQLite: the write lock)
        with self.factory.begin() as s:
            if s.scalar(select(RecordingRow.id).where(
                    RecordingRow.condition_id == condition_id)) is not None:
                return  # an upload arrived meanwhile; it wins
            row = RecordingRow(condition_id=condition_id, source="simulator",
                               sample_rate=enc.sample_rate, n_samples=enc.n_samples,
                               channels=enc.channels, data=enc.data, sha256=enc.sha256,
                               features=features_to_json(fs, self.config.transient_s))
            s.add(row)
            cond = existing(s, Condition, condition_id)
            now = utcnow()
            cond.steady_at = cond.steady_at or now
            cond.ended_at = now
            s.flush()
            audit.record(s, "device:virtual", "recording.store", "recording", row.id, None,
                         {"condition_id": condition_id, "source": "simulator",
                          "n_samples": enc.n_samples})
            events.publish(s, session_stream(session_id), "recording_stored",
                           {"condition_id": condition_id, "recording_id": row.id,
                            "n_samples": enc.n_samples})


def require_session(db: Session, session_id: int) -> StudySession:
    """The session ``session_id``, or DomainError 404."""
    visit = db.get(StudySession, session_id)
    if visit is None:
        raise DomainError("not_found", f"session {session_id} not found", status=404)
    return visit


def start_walk(db: Session, actor: Actor, walkers: SessionWalkers, session_id: int,
               condition_id: int, speedup: float) -> dict[str, Any]:
    """Walk ``condition_id`` of an open data-collection session on the virtual Lokomat, once
    the request commits (audited); 409 for another session, 404 for a condition not in it."""
    visit = require_session(db, session_id)
    if visit.kind != "data_collection" or visit.status != "open":
        raise DomainError("not_open", "only an open data-collection session can be walked",
                          status=409)
    cond = db.get(Condition, condition_id)
    if cond is None or cond.session_id != session_id:
        raise DomainError("not_found", f"condition {condition_id} is not in this session",
                          "condition_id", status=404)
    audit.record(db, actor, "session.virtual_walk", "session", session_id, None,
                 {"condition_id": cond.id, "speedup": speedup})
    cond_id = cond.id
    on_commit(db, lambda: walkers.walk(session_id, cond_id, speedup))
    return {"session_id": session_id, "condition_id": cond_id, "speedup": speedup,
            "walking": True}


def stop_walk(db: Session, actor: Actor, walkers: SessionWalkers, session_id: int) -> None:
    """Stop the session's virtual walk now (audited)."""
    require_session(db, session_id)
    walkers.stop(session_id)
    audit.record(db, actor, "session.virtual_stop", "session", session_id)


def walk_state(walkers: SessionWalkers, session_id: int) -> dict[str, Any]:
    """The session stream's ``state`` snapshot: which condition walks."""
    return {"session_id": session_id, "walking_condition_id": walkers.walking(session_id)}
