"""The trial engine: device samples → steady-state measurement → recommendation → event.

One :class:`TrialEngine` per app process holds a runtime per live trial: the samples since the
current settings took effect. When the transient has passed and the rated window is full (15 s +
60 s, paper Appendix; :mod:`gaitloop.core.protocol`), it builds a
:class:`~gaitloop.core.signals.Recording`, computes its features and keeps them on the step.

The strategy is then asked with the same information, in the same order, as ``simulate trials``
gives it: a strategy that reads the current walk's ratings (``forward``) is asked once that walk
is rated — at once when the ratings were saved during the walk, otherwise when they arrive
(:meth:`TrialEngine.ratings_saved`, the ``measured`` event says it waits) or when the clinician
asks for a recommendation without them (:meth:`TrialEngine.recommend_unrated`). Other strategies
are asked when the measurement completes. The recommendation is committed on the step once (the
first request wins; later ratings never change it, so an answer always belongs to the
recommendation that was shown) and published as ``recommendation`` (or ``stop``) — and only
then is the recording stored with its features on the step's condition (:class:`~gaitloop.runtime.recording_writer.RecordingWriter`; docs/architecture.md
says what a failed or interrupted store leaves). Between measurements it forwards decimated
signals (~25 Hz) as ephemeral ``measurement`` events for live plots.

Commands reach a running trial as persisted events (``settings_applied``, ``trial_finished``), so
an apply handled by any app worker reaches the worker whose device is walking the subject.
Samples of one external trial must reach one app process (sticky routing), because the sample
buffer lives in memory; see docs/architecture.md.

A virtual trial's device walks in the process that holds its lease
(:mod:`gaitloop.trials.device_leases`). When that process stops, another one — or the same one,
restarted — takes the lease and walks the trial again from its current settings
(:meth:`TrialEngine.resume_virtual`, at start-up, and with several app processes every
:data:`RESUME_EVERY_S`), with an
audit entry and a ``device_resumed`` event, so a virtual trial never stalls silently.
"""

from __future__ import annotations

import logging
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sqlalchemy import bindparam, exists, func, select, update
from sqlalchemy.orm import Session, aliased, sessionmaker

from gaitloop.core.features import extract_features
from gaitloop.core.protocol import RATED_S, TRANSIENT_S
from gaitloop.core.settings import SETTING_KEYS, as_array
from gaitloop.core.signals import Recording, RecordingError
from gaitloop.db.base import UTCDateTime, utcnow
from gaitloop.db.engine import mark_urgent, read_only
from gaitloop.db.models import Condition, StudySession, Subject, Trial, TrialStep
from gaitloop.db.rows import existing
from gaitloop.formats.feature_json import features_to_json
from gaitloop.runtime import audit, events
from gaitloop.runtime.plot_feed import PlotFeed
from gaitloop.runtime.recording_writer import (
    PendingRecording,
    RecordingWriter,
    report_lost_recordings,
)
from gaitloop.runtime.virtual_device import VirtualDevice, body_seed, virtual_body
from gaitloop.trials.actions import current_step
from gaitloop.trials.device_leases import DeviceLeases
from gaitloop.trials.recommenders import (
    TrialContext,
    phase_ratings,
    recommend,
    trial_context,
)

log = logging.getLogger("gaitloop.engine")

__all__ = ["EngineConfig", "TrialEngine"]



@dataclass(frozen=True)
class EngineConfig:
    """Measurement timing in device seconds."""

    transient_s: float = TRANSIENT_S  # to steady walking after a change (paper Appendix)
    measure_s: float = RATED_S  # the rated window the features are taken from, as simulated
    plot_hz: float = 25.0
    plot_min_interval_s: float = 0.1  # wall time between two live-plot events of one trial
    min_cycles: int = 5


@dataclass
class _Runtime:
    trial_id: int
    step_index: int
    source: str  # simulator | device
    measuring: bool = True
    sample_rate: float | None = None
    chunks: list[dict[str, np.ndarray]] = field(default_factory=list)
    n: int = 0
    last_event_id: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock)
    device: Any = None
    wake: Any = None  # ThreadSubscription on the trial's stream
    last_poll: float = 0.0
    measured_at: float | None = None  # monotonic time the measurement completed (latency bench)
    store: Future[bool] | None = None  # the latest recording's store (RecordingWriter)
    plot: PlotFeed | None = None  # live-plot samples, merged at high speed-ups


COMPLETION_WORKERS = 2  # threads that turn completed measurements into recommendations
RESUME_EVERY_S = 10.0  # how often a process looks for virtual trials nobody walks


class TrialEngine:
    """Live trials of this process.

    A completed measurement is handed to a small pool of worker threads (features,
    recommendation) instead of being processed on the thread that delivered the chunk: when
    many trials complete at once, a few busy threads finish them one after another while the
    event loop and the ingest requests keep getting the interpreter — fifty threads crunching
    at once would starve the loop that sends the events (Python runs one thread at a time).
    """

    def __init__(self, factory: sessionmaker[Session], config: EngineConfig | None = None) -> None:
        self.factory = factory
        self.config = config or EngineConfig()
        self._runtimes: dict[int, _Runtime] = {}
        self._lock = threading.Lock()
        self._completions = ThreadPoolExecutor(COMPLETION_WORKERS,
                                               thread_name_prefix="gaitloop-measure")
        self.recordings = RecordingWriter(factory)
        bind = factory.kw["bind"]
        self.leases = DeviceLeases(bind.engine.url.render_as_string(hide_password=False))
        self._resuming: threading.Thread | None = None
        self._closing = threading.Event()
        self._report_lost()  # what an earlier run committed but never stored (one query)

    # --- lifecycle ------------------------------------------------------------------------
    def runtime(self, trial_id: int) -> _Runtime:
        """The runtime of a trial, created on first use from the database."""
        with self._lock:
            rt = self._runtimes.get(trial_id)
            if rt is not None:
                return rt
        with read_only(self.factory) as session:
            trial = session.get(Trial, trial_id)
            if trial is None:
                raise KeyError(f"trial {trial_id} not found")
            step = current_step(session, trial_id)
            rt = _Runtime(
                trial_id, step.index, "simulator" if trial.device == "virtual" else "device",
                measuring=step.recommendation is None,
                last_event_id=events.last_event_id(session, events.trial_stream(trial_id)),
            )
        with self._lock:
            return self._runtimes.setdefault(trial_id, rt)

    def start_virtual(self, trial_id: int, seed: int | None = None) -> bool:
        """Walk the trial's subject on a virtual Lokomat; False if another process walks it."""
        if not self.leases.claim(trial_id):
            log.warning("trial %s: another app process walks its virtual device", trial_id)
            return False
        rt = self.runtime(trial_id)
        # a read: this runs after the starting request's commit, on the event loop, and a write
        # transaction there would wait for SQLite's write lock while the request holding it
        # waits for the loop to commit (a deadlock until the busy timeout)
        with read_only(self.factory) as session:
            trial = existing(session, Trial, trial_id)
            subject = existing(session, Subject,
                               existing(session, StudySession, trial.session_id).subject_id)
            body = virtual_body(subject.code, subject.height_cm, subject.weight_kg,
                                subject.age_years, subject.sex)
            settings = as_array(trial.current_settings)
            speedup = trial.speedup
        def sink(channels: dict[str, np.ndarray], sample_rate: float) -> None:
            self.ingest(trial_id, channels, sample_rate)

        device = VirtualDevice(
            body, settings, seed=seed if seed is not None else body_seed(f"trial-{trial_id}"),
            sink=sink,
            poll=lambda: self._poll_commands(rt), speedup=speedup,
            walk_s=self.config.transient_s + self.config.measure_s,
        )
        rt.device = device
        device.start()
        return True

    def resume_virtual(self) -> list[int]:
        """Walk again, from their current settings, the running virtual trials that no process
        walks (their process stopped). Each resumed trial gets an audit entry and a
        ``device_resumed`` event. Returns the trials this call resumed."""
        for trial_id in self.leases.lost():  # PostgreSQL restarted: others may walk them now
            log.warning("trial %s: the device lease was lost with its connection", trial_id)
            self.stop(trial_id)
        with read_only(self.factory) as session:
            running = session.scalars(select(Trial.id).where(
                Trial.state == "running", Trial.device == "virtual").order_by(Trial.id)).all()
        resumed = []
        for trial_id in running:
            with self._lock:
                rt = self._runtimes.get(trial_id)
            if rt is not None and rt.device is not None or not self.leases.claim(trial_id):
                continue
            with self.factory.begin() as session:
                trial = session.get(Trial, trial_id)
                if trial is None or trial.state != "running":  # finished meanwhile
                    self.leases.release(trial_id)
                    continue
                step = current_step(session, trial_id)
                audit.record(session, audit.SYSTEM, "trial.device_resumed", "trial", trial_id,
                             None, {"step": step.index, "settings": trial.current_settings})
                events.publish(session, events.trial_stream(trial_id), "device_resumed",
                               {"step": step.index, "settings": trial.current_settings})
            log.info("trial %s: the virtual device walks again from step %s", trial_id,
                     step.index)
            self.start_virtual(trial_id)
            resumed.append(trial_id)
        return resumed

    def start_resuming(self, every_s: float | None = None) -> None:
        """Resume virtual trials now (the app does this at start-up), then every ``every_s``
        seconds if given (several app processes: one that stops is not always restarted)."""
        try:
            self.resume_virtual()
        except Exception:  # e.g. a database without the schema yet
            log.exception("could not look for virtual trials to resume")
        if every_s is None:
            return

        def loop() -> None:
            while not self._closing.wait(every_s):
                try:
                    self.resume_virtual()
                except Exception:  # the database is away: look again next time
                    log.exception("could not look for virtual trials to resume")

        self._resuming = threading.Thread(target=loop, name="gaitloop-resume", daemon=True)
        self._resuming.start()

    def stop(self, trial_id: int) -> None:
        with self._lock:
            rt = self._runtimes.pop(trial_id, None)
        if rt is not None:
            if rt.device is not None:
                rt.device.stop(wait=True)
            if rt.wake is not None:
                events.get_bus().registry.remove(rt.wake)
        self.leases.release(trial_id)

    def close(self) -> None:
        self._closing.set()
        if self._resuming is not None:
            self._resuming.join(timeout=30)
        for trial_id in list(self._runtimes):
            self.stop(trial_id)
        self._completions.shutdown(wait=True)
        self.recordings.close()  # stores what is queued
        self.leases.close()

    def _report_lost(self) -> None:
        try:
            report_lost_recordings(self.factory)
        except Exception:  # e.g. a database without the schema yet; the next start looks again
            log.exception("could not look for recordings lost by an earlier run")

    def active_trials(self) -> list[int]:
        with self._lock:
            return list(self._runtimes)

    # --- commands from other workers --------------------------------------------------------
    def _poll_commands(self, rt: _Runtime) -> tuple[np.ndarray | None, bool]:
        """New settings to walk, or stop, from persisted trial events since the last look.

        Reads the table only when the bus signalled news for the trial, or every 2 s as a
        fallback (a lost signal delays a command, never drops it).
        """
        if rt.wake is None:
            rt.wake = events.subscribe_thread([events.trial_stream(rt.trial_id)])
        now = time.monotonic()
        if not rt.wake.pending() and now - rt.last_poll < 2.0:
            return None, False
        rt.last_poll = now
        with read_only(self.factory) as session:
            new = events.events_after(session, events.trial_stream(rt.trial_id), rt.last_event_id)
        settings = None
        for ev in new:
            rt.last_event_id = ev.id
            if ev.kind == "settings_applied":
                settings = as_array(ev.payload["settings"])
                self.settings_took_effect(rt.trial_id, int(ev.payload["next_step"]))
            elif ev.kind == "trial_finished":
                with self._lock:
                    self._runtimes.pop(rt.trial_id, None)
                events.get_bus().registry.remove(rt.wake)
                self.leases.release(rt.trial_id)
                return None, True
        return settings, False

    def settings_took_effect(self, trial_id: int, step_index: int) -> None:
        """The device walks new settings now: start measuring step ``step_index`` afresh."""
        rt = self.runtime(trial_id)
        with rt.lock:
            rt.step_index = step_index
            rt.chunks, rt.n, rt.measuring = [], 0, True

    # --- samples ----------------------------------------------------------------------------
    def ingest(self, trial_id: int, channels: dict[str, np.ndarray], sample_rate: float) -> dict:
        """Accept a chunk of samples (all channels, same length) for a running trial."""
        rt = self.runtime(trial_id)
        n = len(channels["gait_index"])
        with rt.lock:
            if rt.sample_rate is None:
                rt.sample_rate = float(sample_rate)
            elif abs(rt.sample_rate - sample_rate) > 1e-9:
                raise RecordingError(
                    f"sample rate changed from {rt.sample_rate:g} to {sample_rate:g} Hz",
                    channel="sample_rate")
            needed = (self.config.transient_s + self.config.measure_s) * sample_rate
            if not rt.measuring:
                self._publish_plot(rt, channels, sample_rate, None)
                return {"accepted": n, "measuring": False}
            rt.chunks.append({k: np.asarray(v, dtype=float) for k, v in channels.items()})
            rt.n += n
            progress = min(1.0, rt.n / needed)
            self._publish_plot(rt, channels, sample_rate, progress)
            if rt.n < needed:
                return {"accepted": n, "measuring": True, "progress": round(progress, 3)}
            recording = Recording(sample_rate, {
                k: np.concatenate([c[k] for c in rt.chunks]) for k in rt.chunks[0]})
            rt.chunks, rt.n, rt.measuring = [], 0, False
            step_index = rt.step_index
        rt.measured_at = time.monotonic()
        self._completions.submit(self._complete_logged, rt, step_index, recording)
        return {"accepted": n, "measuring": False, "measured_step": step_index}

    def _complete_logged(self, rt: _Runtime, step_index: int, recording: Recording) -> None:
        try:
            self._measurement_complete(rt, step_index, recording)
        except Exception:  # reported, never silently lost; the step can be measured again
            log.exception("trial %s step %s: measurement could not be processed",
                          rt.trial_id, step_index)
            with self._lock:
                live = self._runtimes.get(rt.trial_id) is rt
            if live:
                self.settings_took_effect(rt.trial_id, step_index)

    def _publish_plot(
        self, rt: _Runtime, ch: dict[str, np.ndarray], fs: float, progress: float | None
    ) -> None:
        """Decimated joint angles for live plots, with how far the measurement has got.

        Called under ``rt.lock``. Consecutive chunks are merged into one event while less than
        ``plot_min_interval_s`` of wall time has passed (only an accelerated device is that fast).
        """
        if rt.plot is None:
            rt.plot = PlotFeed(self.config.plot_hz, self.config.plot_min_interval_s)
        payload = rt.plot.push(ch, fs, step=rt.step_index, measuring=progress is not None,
                               progress=None if progress is None else round(progress, 3))
        if payload is not None:
            events.publish_ephemeral(events.trial_stream(rt.trial_id), "measurement", payload)

    def _measurement_complete(self, rt: _Runtime, step_index: int, recording: Recording) -> None:
        """Features → recommendation → committed and pushed; then the recording is stored.

        The critical path holds only what the recommendation needs: the features, one read of
        the trial's context, and one short write (the step's recommendation, the condition's
        times, the event). Validation for storage, compression, checksum and the INSERT of the
        signals follow on :class:`RecordingWriter`'s thread, after the event has gone out.
        """
        previous = rt.store
        if previous is not None and not previous.done():
            # the trial's earlier recording is stored first (the forward strategy reads the
            # earlier steps' features, and a trial's stores stay in order)
            wait([previous], timeout=30.0)
        try:
            fs = extract_features(recording, skip_s=self.config.transient_s)  # validates
        except RecordingError as exc:
            log.warning("trial %s step %s: unusable measurement (%s); measuring again",
                        rt.trial_id, step_index, exc)
            with self.factory.begin() as session:
                events.publish(session, events.trial_stream(rt.trial_id), "measurement_failed",
                               {"step": step_index, "reason": str(exc)})
            self.settings_took_effect(rt.trial_id, step_index)
            return
        # The recommendation before the write transaction: on SQLite it holds the database's
        # one write lock, which all live trials share.
        features = fs.mean_legs()
        with read_only(self.factory) as session:
            ctx = trial_context(session, rt.trial_id)
            if ctx is None or not ctx.awaiting or ctx.step_index != step_index:
                return  # finished, or settings changed meanwhile: this measurement is nobody's
            recommendation = (recommend(session, ctx, features)
                              if _ready(session, ctx, with_ratings=True) else None)
        with self.factory.begin() as session:
            mark_urgent(session)  # SQLite: ahead of the request writes waiting for the lock
            if not _record_measurement(session, ctx, features, recommendation):
                return  # the step moved on between the read and the write
            if recommendation is not None:
                _publish_recommendation(session, ctx, recommendation)
            else:
                events.publish(session, events.trial_stream(rt.trial_id), "measured",
                               {"step": step_index, "awaiting": "ratings"})
        if recommendation is None:
            # ratings saved between the read above and the commit found no features yet
            self.ratings_saved(rt.trial_id, step_index)
        if ctx.condition_id is None:
            log.error("trial %s step %s has no condition: its recording cannot be stored",
                      rt.trial_id, step_index)
            return
        rt.store = self.recordings.submit(PendingRecording(
            rt.trial_id, step_index, ctx.condition_id, rt.source, recording,
            features_to_json(fs, self.config.transient_s)))

    # --- recommendations that wait for the walk's ratings -----------------------------------
    def ratings_saved(self, trial_id: int, step_index: int) -> None:
        """The walk of ``step_index`` was rated: recommend now if it was measured and waits."""
        self._completions.submit(self._recommend_logged, trial_id, step_index, True)

    def recommend_unrated(self, trial_id: int, step_index: int) -> None:
        """The clinician asked for a recommendation without the walk's ratings."""
        self._completions.submit(self._recommend_logged, trial_id, step_index, False)

    def _recommend_logged(self, trial_id: int, step_index: int, with_ratings: bool) -> None:
        try:
            self._recommend_measured(trial_id, step_index, with_ratings)
        except Exception:  # reported; the step keeps waiting and can be asked again
            log.exception("trial %s step %s: recommendation failed", trial_id, step_index)

    def _recommend_measured(self, trial_id: int, step_index: int, with_ratings: bool) -> bool:
        """Recommend for a measured step that still waits; False when there is nothing to do
        (not measured yet, already recommended, not rated yet, or no longer current)."""
        with read_only(self.factory) as session:
            ctx = trial_context(session, trial_id)
            if (ctx is None or not ctx.awaiting or ctx.step_index != step_index
                    or ctx.measured_features is None):
                return False
            if not _ready(session, ctx, with_ratings=with_ratings):
                return False
            recommendation = recommend(session, ctx, ctx.measured_features,
                                       with_ratings=with_ratings)
        with self.factory.begin() as session:
            mark_urgent(session)
            if not _record_recommendation(session, ctx, recommendation):
                return False  # another request recommended first
            _publish_recommendation(session, ctx, recommendation)
        return True


def _ready(session: Session, ctx: TrialContext, *, with_ratings: bool) -> bool:
    """The strategy may be asked now: it does not wait for ratings (or is asked without them),
    or the step's walk is rated in all four phases."""
    if not (with_ratings and ctx.reads_ratings):
        return True
    return ctx.condition_id is not None and phase_ratings(session, ctx.condition_id) is not None


def _publish_recommendation(session: Session, ctx: TrialContext, rec: dict[str, Any]) -> None:
    kind = "stop" if rec["stop"] else "recommendation"
    events.publish_core(session, events.trial_stream(ctx.trial_id), kind,
                        {"step": ctx.step_index, "recommendation": rec})


_later_step = aliased(TrialStep)
_STILL_AWAITING = (  # the step has no recommendation, the trial runs, the step is its latest
    TrialStep.id == bindparam("b_step"), TrialStep.recommendation.is_(None),
    exists().where(Trial.id == bindparam("b_trial"), Trial.state == "running"),
    ~exists().where(_later_step.trial_id == bindparam("b_trial"),
                    _later_step.index > bindparam("b_index")),
)
_RECOMMEND = (
    update(TrialStep).where(*_STILL_AWAITING)
    .values(recommendation=bindparam("rec"), algorithm_stop=bindparam("stop"))
)
_MEASURE = (  # the measurement alone: the strategy waits for the walk's ratings
    update(TrialStep).where(*_STILL_AWAITING).values(measured_features=bindparam("features"))
)
_MEASURE_RECOMMEND = (  # two statements: JSON would store a None recommendation as 'null'
    update(TrialStep).where(*_STILL_AWAITING)
    .values(measured_features=bindparam("features"), recommendation=bindparam("rec"),
            algorithm_stop=bindparam("stop"))
)
_MEASURED = (
    update(Condition)
    .where(Condition.id == bindparam("b_condition"))
    .values(steady_at=func.coalesce(Condition.steady_at, bindparam("now", type_=UTCDateTime)),
            ended_at=bindparam("now", type_=UTCDateTime))
)  # both built once: they run on every completed measurement


def _record_recommendation(session: Session, ctx: TrialContext, rec: dict[str, Any]) -> bool:
    """Store ``rec`` on the context's step if that step still awaits it (the trial runs, the
    step is its latest and has no recommendation). Returns False (nothing written) otherwise."""
    res = session.connection().execute(_RECOMMEND, {
        "b_step": ctx.step_id, "b_trial": ctx.trial_id, "b_index": ctx.step_index, "rec": rec,
        "stop": bool(rec["stop"])})
    return res.rowcount == 1


def _record_measurement(session: Session, ctx: TrialContext, features: np.ndarray,
                        rec: dict[str, Any] | None) -> bool:
    """Keep the measured features (4, 12) on the context's step, with ``rec`` when the strategy
    was asked already, if the step still awaits them; the condition's steady/end times with
    them. Returns False (nothing written) otherwise."""
    conn = session.connection()
    params = {"b_step": ctx.step_id, "b_trial": ctx.trial_id, "b_index": ctx.step_index,
              "features": np.asarray(features, dtype=float).tolist()}
    if rec is None:
        res = conn.execute(_MEASURE, params)
    else:
        res = conn.execute(_MEASURE_RECOMMEND, {**params, "rec": rec, "stop": bool(rec["stop"])})
    if res.rowcount != 1:
        return False
    if ctx.condition_id is not None:
        conn.execute(_MEASURED, {"b_condition": ctx.condition_id, "now": utcnow()})
    return True


def settings_dict(values: np.ndarray) -> dict[str, float]:
    return {k: float(v) for k, v in zip(SETTING_KEYS, values, strict=True)}
