"""Device ingest: the path a robot adapter pushes samples and applied settings through.

A robot adapter authenticates with a service token (``Authorization: Bearer``, scope ingest),
watches ``GET /trials/{id}/events`` for ``settings_applied``, applies them on the robot, confirms
with ``POST /devices/{trial_id}/settings``, and streams samples in chunks to
``POST /devices/{trial_id}/samples``. The virtual Lokomat uses the same engine entry points
in-process.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from fastapi import APIRouter, Depends, Request
from sqlalchemy.orm import Session

from gaitloop.accounts.dependencies import Principal, require_device
from gaitloop.core.settings import SETTING_KEYS
from gaitloop.core.signals import KNOWN_CHANNELS, REQUIRED_CHANNELS, RecordingError
from gaitloop.db.hooks import on_commit
from gaitloop.db.models import Trial
from gaitloop.runtime import audit, events
from gaitloop.trials.actions import current_step
from gaitloop.trials.schemas import DeviceSettingsIn, SamplesIn
from gaitloop.web.deps import get_db, reads_only
from gaitloop.web.errors import APIError
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, prefix="/devices", tags=["devices"])
_device = require_device("admin")
MAX_CHUNK_SAMPLES = 20_000


def _external_trial(db: Session, trial_id: int) -> Trial:
    trial = db.get(Trial, trial_id)
    if trial is None:
        raise APIError(404, "not_found", f"trial {trial_id} not found")
    if trial.state != "running":
        raise APIError(409, "trial_finished", f"trial {trial_id} is {trial.state}")
    if trial.device != "external":
        raise APIError(409, "virtual_device", "this trial is walked by the virtual device")
    return trial


@router.post("/{trial_id}/samples", summary="A chunk of samples from the robot")
@reads_only
def samples(trial_id: int, body: SamplesIn, request: Request, db: Session = Depends(get_db, scope="function"),
            _: Principal = Depends(_device)) -> dict[str, Any]:
    _external_trial(db, trial_id)
    missing = [c for c in REQUIRED_CHANNELS if c not in body.channels]
    if missing:
        raise APIError(422, "invalid", f"missing channel(s): {', '.join(missing)}", missing[0])
    unknown = sorted(set(body.channels) - KNOWN_CHANNELS - {"time"})
    if unknown:
        raise APIError(422, "invalid", f"unknown channel {unknown[0]!r}", unknown[0])
    lengths = {len(v) for v in body.channels.values()}
    if len(lengths) != 1:
        raise APIError(422, "invalid", "all channels of a chunk need the same number of samples",
                       "channels")
    n = lengths.pop()
    if not 1 <= n <= MAX_CHUNK_SAMPLES:
        raise APIError(422, "invalid", f"a chunk holds 1–{MAX_CHUNK_SAMPLES} samples", "channels")
    arrays = {k: np.asarray(v, dtype=float) for k, v in body.channels.items() if k != "time"}
    for k, v in arrays.items():
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise APIError(422, "invalid", f"{k}: non-finite value at sample {int(bad[0])}", k)
    # The engine stores measurements in its own transactions; this request's session only read
    # (no write lock): end its transaction and give its connection back before the work.
    db.commit()
    try:
        return request.app.state.trial_engine.ingest(trial_id, arrays, body.sample_rate)
    except RecordingError as exc:
        raise APIError(422, "invalid", str(exc), exc.channel) from None


@router.post("/{trial_id}/settings", summary="Settings now in effect on the robot")
def settings_applied(trial_id: int, body: DeviceSettingsIn, request: Request,
                     db: Session = Depends(get_db, scope="function"),
                     who: Principal = Depends(_device)) -> dict[str, Any]:
    trial = _external_trial(db, trial_id)
    target = trial.current_settings
    differ = [k for k in SETTING_KEYS if k in body.settings
              and abs(float(body.settings[k]) - float(target[k])) > 1e-6]
    missing = [k for k in SETTING_KEYS if k not in body.settings]
    if missing:
        raise APIError(422, "invalid", f"missing setting(s): {', '.join(missing)}", missing[0])
    if differ:
        raise APIError(409, "settings_mismatch",
                       f"the robot reports {differ[0]}={body.settings[differ[0]]:g}, the trial's "
                       f"target is {target[differ[0]]:g}; apply the robot's settings first",
                       differ[0])
    step = current_step(db, trial_id)
    audit.record(db, who, "device.settings", "trial", trial_id, None,
                 {"settings": body.settings, "step": step.index})
    events.publish(db, events.trial_stream(trial_id), "device_settings",
                   {"step": step.index, "settings": body.settings})
    engine = request.app.state.trial_engine

    index = step.index
    on_commit(db, lambda: engine.settings_took_effect(trial_id, index))
    return {"step": index, "measuring": True}
