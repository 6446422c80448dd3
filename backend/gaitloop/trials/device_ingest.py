"""Device ingest as units of work: a robot adapter's sample chunks and its confirmation of the
settings now in effect (``/devices/{trial_id}/…``), for trials walked by an external device."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from sqlalchemy.orm import Session

from gaitloop.core.settings import SETTING_KEYS
from gaitloop.core.signals import KNOWN_CHANNELS, REQUIRED_CHANNELS, RecordingError
from gaitloop.db.hooks import on_commit
from gaitloop.db.models import Trial
from gaitloop.runtime import audit, events
from gaitloop.runtime.audit import Actor
from gaitloop.trials.actions import TrialError, current_step

if TYPE_CHECKING:
    from gaitloop.trials.engine import TrialEngine

__all__ = ["DEVICE_EVENT_KINDS", "MAX_CHUNK_SAMPLES", "confirm_settings", "device_state",
           "external_trial", "ingest_samples"]

MAX_CHUNK_SAMPLES = 20_000

#: what a robot adapter is told on ``GET /devices/{trial_id}/events``: the commands it acts on,
#: nothing of the ratings or answers (it needs none of them)
DEVICE_EVENT_KINDS = frozenset({"settings_applied", "trial_finished", "measurement_failed"})


def _trial(db: Session, trial_id: int) -> Trial:
    trial = db.get(Trial, trial_id)
    if trial is None:
        raise TrialError("not_found", f"trial {trial_id} not found", status=404)
    return trial


def _walked_externally(trial: Trial) -> Trial:
    if trial.device != "external":
        raise TrialError("virtual_device", "this trial is walked by the virtual device",
                         status=409)
    return trial


def external_trial(db: Session, trial_id: int) -> Trial:
    """The running trial ``trial_id`` walked by an external device: 404, or 409 for a trial that
    ended or that the virtual device walks."""
    trial = _trial(db, trial_id)
    if trial.state != "running":
        raise TrialError("trial_finished", f"trial {trial_id} is {trial.state}", status=409)
    return _walked_externally(trial)


def watched_trial(db: Session, trial_id: int) -> Trial:
    """A trial walked by an external device, running or ended (an adapter learns of the end):
    404, or 409 for a trial that the virtual device walks."""
    return _walked_externally(_trial(db, trial_id))


def device_state(db: Session, trial_id: int) -> dict[str, Any]:
    """What a robot adapter needs to (re)start: the trial's state, the step being walked and
    the settings to run (the first event of ``GET /devices/{trial_id}/events``)."""
    trial = watched_trial(db, trial_id)
    return {"trial": trial.id, "state": trial.state, "step": current_step(db, trial_id).index,
            "settings": dict(trial.current_settings)}


def _chunk(channels: dict[str, list[float]]) -> dict[str, np.ndarray]:
    """The chunk's channels as arrays (``time`` left out), or TrialError 422 naming the channel
    that is missing, unknown, of another length or not finite."""
    missing = [c for c in REQUIRED_CHANNELS if c not in channels]
    if missing:
        raise TrialError("invalid", f"missing channel(s): {', '.join(missing)}", missing[0])
    unknown = sorted(set(channels) - KNOWN_CHANNELS - {"time"})
    if unknown:
        raise TrialError("invalid", f"unknown channel {unknown[0]!r}", unknown[0])
    lengths = {len(v) for v in channels.values()}
    if len(lengths) != 1:
        raise TrialError("invalid", "all channels of a chunk need the same number of samples",
                         "channels")
    n = lengths.pop()
    if not 1 <= n <= MAX_CHUNK_SAMPLES:
        raise TrialError("invalid", f"a chunk holds 1–{MAX_CHUNK_SAMPLES} samples", "channels")
    arrays = {k: np.asarray(v, dtype=float) for k, v in channels.items() if k != "time"}
    for k, v in arrays.items():
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise TrialError("invalid", f"{k}: non-finite value at sample {int(bad[0])}", k)
    return arrays


def ingest_samples(db: Session, engine: TrialEngine, trial_id: int,
                   channels: dict[str, list[float]], sample_rate: float) -> dict[str, Any]:
    """Check a chunk and hand it to ``engine`` (``{accepted, measuring, progress?,
    measured_step?}``).

    ``db`` is the request's read transaction: the engine stores measurements in transactions
    of its own, so this ends ``db``'s transaction (giving its connection back) before the work.
    A chunk the engine refuses (its sample rate changed) is a TrialError 422.
    """
    external_trial(db, trial_id)
    arrays = _chunk(channels)
    db.commit()
    try:
        return engine.ingest(trial_id, arrays, sample_rate)
    except RecordingError as exc:
        raise TrialError("invalid", str(exc), exc.channel) from None


def confirm_settings(db: Session, actor: Actor, engine: TrialEngine, trial_id: int,
                     settings: dict[str, float]) -> dict[str, Any]:
    """The robot reports ``settings`` in effect: they must equal the trial's target (422 for a
    missing setting, 409 ``settings_mismatch``); audited and published as ``device_settings``,
    and the current step's measurement starts on ``engine`` once the caller commits."""
    trial = external_trial(db, trial_id)
    target = trial.current_settings
    differ = [k for k in SETTING_KEYS if k in settings
              and abs(float(settings[k]) - float(target[k])) > 1e-6]
    missing = [k for k in SETTING_KEYS if k not in settings]
    if missing:
        raise TrialError("invalid", f"missing setting(s): {', '.join(missing)}", missing[0])
    if differ:
        raise TrialError("settings_mismatch",
                         f"the robot reports {differ[0]}={settings[differ[0]]:g}, the trial's "
                         f"target is {target[differ[0]]:g}; apply the robot's settings first",
                         differ[0], status=409)
    step = current_step(db, trial_id)
    audit.record(db, actor, "device.settings", "trial", trial_id, None,
                 {"settings": settings, "step": step.index})
    events.publish(db, events.trial_stream(trial_id), "device_settings",
                   {"step": step.index, "settings": settings})
    index = step.index
    on_commit(db, lambda: engine.settings_took_effect(trial_id, index))
    return {"step": index, "measuring": True}
