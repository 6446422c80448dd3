"""The trial engine: device samples → steady-state measurement → recommendation → event.

One :class:`TrialEngine` per app process holds a runtime per live trial: the samples since the
current settings took effect. When the transient has passed (15 s, paper Appendix) and the
measurement window is full, it builds a :class:`~gaitloop.core.signals.Recording`, stores it with
its features on the step's condition, asks the trial's recommender, stores the recommendation on
the step and publishes ``recommendation`` (or ``stop``). Between measurements it forwards
decimated signals (~25 Hz) as ephemeral ``measurement`` events for live plots.

Commands reach a running trial as persisted events (``settings_applied``, ``trial_finished``), so
an apply handled by any app worker reaches the worker whose device is walking the subject.
Samples of one external trial must reach one app process (sticky routing), because the sample
buffer lives in memory; see docs/architecture.md.
"""

from __future__ import annotations

import logging
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.core.features import extract_features
from gaitloop.core.settings import SETTING_KEYS, as_array
from gaitloop.core.signals import Recording, RecordingError, plot_payload
from gaitloop.db.base import utcnow
from gaitloop.db.engine import read_only
from gaitloop.db.models import Condition, StudySession, Subject, Trial, TrialStep
from gaitloop.db.models import Recording as RecordingRow
from gaitloop.services import events
from gaitloop.services.feature_store import features_to_json
from gaitloop.services.recording_store import encode_recording
from gaitloop.services.trials import current_step

log = logging.getLogger("gaitloop.engine")

__all__ = ["EngineConfig", "TrialEngine"]



@dataclass(frozen=True)
class EngineConfig:
    """Measurement timing in device seconds."""

    transient_s: float = 15.0  # paper Appendix: ~15 s to steady state after a change
    measure_s: float = 30.0  # steady walking used for the features (≈ 15–20 strides)
    plot_hz: float = 25.0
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


COMPLETION_WORKERS = 2  # threads that turn completed measurements into recommendations


class TrialEngine:
    """Live trials of this process.

    A completed measurement is handed to a small pool of worker threads (features, storage,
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

    def start_virtual(self, trial_id: int, seed: int | None = None) -> None:
        """Walk the trial's subject on a virtual Lokomat."""
        from gaitloop.services.virtual_device import VirtualDevice, body_seed, virtual_body

        rt = self.runtime(trial_id)
        with self.factory() as session:
            trial = session.get(Trial, trial_id)
            subject = session.get(Subject, session.get(StudySession, trial.session_id).subject_id)
            body = virtual_body(subject.code, subject.height_cm, subject.weight_kg,
                                subject.age_years, subject.sex)
            settings = as_array(trial.current_settings)
            speedup = trial.speedup
        device = VirtualDevice(
            body, settings, seed=seed if seed is not None else body_seed(f"trial-{trial_id}"),
            sink=lambda ch, fs: self.ingest(trial_id, ch, fs),
            poll=lambda: self._poll_commands(rt), speedup=speedup,
        )
        rt.device = device
        device.start()

    def stop(self, trial_id: int) -> None:
        with self._lock:
            rt = self._runtimes.pop(trial_id, None)
        if rt is None:
            return
        if rt.device is not None:
            rt.device.stop(wait=True)
        if rt.wake is not None:
            events.get_bus().registry.remove(rt.wake)

    def close(self) -> None:
        for trial_id in list(self._runtimes):
            self.stop(trial_id)
        self._completions.shutdown(wait=True)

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
        """Decimated joint angles for live plots, with how far the measurement has got."""
        payload = plot_payload(ch, fs, self.config.plot_hz)
        payload.update(step=rt.step_index, measuring=progress is not None,
                       progress=None if progress is None else round(progress, 3))
        events.publish_ephemeral(events.trial_stream(rt.trial_id), "measurement", payload)

    def _measurement_complete(self, rt: _Runtime, step_index: int, recording: Recording) -> None:
        try:
            rec = recording.validated()
            fs = extract_features(rec, skip_s=self.config.transient_s)
        except RecordingError as exc:
            log.warning("trial %s step %s: unusable measurement (%s); measuring again",
                        rt.trial_id, step_index, exc)
            with self.factory.begin() as session:
                events.publish(session, events.trial_stream(rt.trial_id), "measurement_failed",
                               {"step": step_index, "reason": str(exc)})
            self.settings_took_effect(rt.trial_id, step_index)
            return
        # Compression, serialisation and the recommendation itself before the write transaction:
        # on SQLite it holds the database's one write lock, which 50 live trials share.
        enc = encode_recording(rec)
        stored = features_to_json(fs, self.config.transient_s)
        with read_only(self.factory) as session:
            trial, step = self._measured_step(session, rt.trial_id, step_index)
            if step is None:
                return
            settings = dict(trial.current_settings)
            from gaitloop.services.recommenders import recommend_for_trial

            recommendation = recommend_for_trial(session, trial, step, fs.mean_legs())
        with self.factory.begin() as session:
            trial, step = self._measured_step(session, rt.trial_id, step_index)
            if step is None or dict(trial.current_settings) != settings:
                return  # settings changed meanwhile; this measurement belongs to nothing
            cond = session.get(Condition, step.condition_id)
            session.add(RecordingRow(
                condition_id=cond.id, source=rt.source, sample_rate=enc.sample_rate,
                n_samples=enc.n_samples, channels=enc.channels, data=enc.data, sha256=enc.sha256,
                features=stored))
            now = utcnow()
            cond.steady_at = cond.steady_at or now
            cond.ended_at = now
            step.recommendation = recommendation
            step.algorithm_stop = bool(recommendation["stop"])
            kind = "stop" if recommendation["stop"] else "recommendation"
            events.publish(session, events.trial_stream(rt.trial_id), kind,
                           {"step": step_index, "recommendation": recommendation})

    @staticmethod
    def _measured_step(
        session: Session, trial_id: int, step_index: int
    ) -> tuple[Trial | None, TrialStep | None]:
        """The running trial and its step ``step_index`` if that step still awaits this
        measurement's recommendation (else ``(trial, None)``)."""
        trial = session.get(Trial, trial_id)
        if trial is None or trial.state != "running":
            return trial, None
        step = current_step(session, trial_id)
        if step.index != step_index or step.recommendation is not None:
            return trial, None
        return trial, step


def settings_dict(values: np.ndarray) -> dict[str, float]:
    return {k: float(v) for k, v in zip(SETTING_KEYS, values, strict=True)}
