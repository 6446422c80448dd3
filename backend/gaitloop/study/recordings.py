"""Store a condition's recording: parse, validate, compute features, compress, checksum, audit.

One recording per condition (study data is immutable: a second upload is a conflict). Nothing is
written unless every step succeeded. The stored signal matrix is the validated recording (power
channels completed as torque × angular velocity when the file had none) as little-endian float32,
zlib-compressed, with the SHA-256 of the uncompressed bytes (:mod:`gaitloop.formats.recording_blob`); the
audit entry also keeps the SHA-256 of the uploaded file itself.
"""

from __future__ import annotations

import hashlib
import io
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from gaitloop.core.features import extract_features
from gaitloop.core.protocol import TRANSIENT_S
from gaitloop.core.signals import CHANNEL_UNITS, RecordingError
from gaitloop.db.models import Condition, Recording, Trial, TrialStep
from gaitloop.errors import DomainError
from gaitloop.formats.feature_json import features_to_json, skip_s_of
from gaitloop.formats.recording_blob import EncodedRecording, decode_recording, encode_recording
from gaitloop.formats.recording_files import (
    UploadError,
    located_error,
    parse_upload,
    with_file_name,
)
from gaitloop.runtime.audit import Actor, record
from gaitloop.study.channel_maps import ChannelMapNotFound, device_map_name, merged_channel_map

__all__ = ["PreparedUpload", "UploadError", "metadata", "prepare_upload", "recording_csv",
           "recording_of", "require_recording", "store_prepared", "store_upload"]


def recording_of(db: Session, condition_id: int) -> Recording | None:
    return db.scalar(select(Recording).where(Recording.condition_id == condition_id))


def require_recording(db: Session, condition_id: int) -> Recording:
    """The condition's recording, or DomainError 404."""
    row = recording_of(db, condition_id)
    if row is None:
        raise DomainError("not_found", f"condition {condition_id} has no recording",
                          "condition_id", status=404)
    return row


@dataclass(frozen=True)
class PreparedUpload:
    """A checked recording ready to store: what :func:`prepare_upload` computed from a file."""

    raw_sha256: str
    raw_bytes: int
    format: str
    encoded: EncodedRecording
    features: dict[str, Any]
    transient_s: float
    filename: str | None
    channel_map: dict[str, str] | None
    converted: Any


def prepare_upload(
    raw: bytes,
    fmt: str,
    sample_rate: float | None = None,
    *,
    transient_s: float = TRANSIENT_S,
    channel_map: Mapping[str, str] | None = None,
    filename: str | None = None,
) -> PreparedUpload:
    """Parse and check ``raw`` (``fmt`` csv | json) and compute its features; no database.

    Args:
        raw: the uploaded file's bytes.
        fmt: ``csv`` or ``json``.
        sample_rate: Hz; see :func:`parse_upload`.
        transient_s: seconds at the start left out of the features (≥ 0 and shorter than the
            recording; 0 for a recording of the steady walk only). Stored as ``skip_s``.
        channel_map: ``{file column: gaitloop channel}``, see :func:`parse_upload`.
        filename: the uploaded file's name; every error message starts with it.

    Raises:
        UploadError (422) naming the file, row and column.
    """
    if isinstance(transient_s, bool) or not math.isfinite(transient_s) or transient_s < 0:
        raise with_file_name(UploadError(
            f"transient_s: {transient_s!r} s; the transient is a number of seconds ≥ 0",
            "transient_s"), filename)
    parsed = parse_upload(raw, fmt, sample_rate, channel_map=channel_map, filename=filename)
    rec = parsed.recording
    if transient_s >= rec.duration_s:
        raise with_file_name(UploadError(
            f"{parsed.locate(rec.n_samples - 1, 'time')}: transient_s = {transient_s:g} s is "
            f"not shorter than the recording ({rec.duration_s:g} s)", "transient_s"), filename)
    try:
        features = extract_features(rec, float(transient_s))
    except RecordingError as exc:
        err = located_error(exc, parsed.locate, f"features cannot be computed with transient_s = "
                                           f"{transient_s:g} s: ")
        raise with_file_name(err, filename) from None
    return PreparedUpload(
        raw_sha256=hashlib.sha256(raw).hexdigest(), raw_bytes=len(raw), format=parsed.format,
        encoded=encode_recording(rec), features=features_to_json(features, transient_s),
        transient_s=float(transient_s), filename=filename,
        channel_map=dict(channel_map) if channel_map else None, converted=parsed.converted)


def store_prepared(db: Session, actor: Actor, condition: Condition,
                   prepared: PreparedUpload) -> Recording:
    """Store a :func:`prepare_upload` result as ``condition``'s recording, with its audit entry.

    Raises:
        UploadError (409) when the condition already has a recording.
    """
    _refuse_second(db, condition, prepared.filename)
    enc = prepared.encoded
    row = Recording(
        condition_id=condition.id, source="device" if actor.kind == "device" else "upload",
        sample_rate=enc.sample_rate, n_samples=enc.n_samples, channels=enc.channels,
        data=enc.data, sha256=enc.sha256, features=prepared.features,
    )
    db.add(row)
    db.flush()
    record(db, actor, "recording.create", "recording", row.id, after={
        "condition_id": condition.id, "source": row.source, "format": prepared.format,
        "sample_rate": row.sample_rate, "n_samples": row.n_samples, "channels": row.channels,
        "sha256": row.sha256, "file_sha256": prepared.raw_sha256, "bytes": prepared.raw_bytes,
        "filename": prepared.filename, "transient_s": prepared.transient_s,
        "channel_map": prepared.channel_map, "converted_units": prepared.converted or None,
    })
    return row


def store_upload(
    db: Session,
    actor: Actor,
    condition: Condition,
    raw: bytes,
    fmt: str,
    sample_rate: float | None = None,
    *,
    transient_s: float = TRANSIENT_S,
    channel_map: Mapping[str, str] | None = None,
    channel_map_name: str | None = None,
    device_id: int | None = None,
    filename: str | None = None,
) -> Recording:
    """Validate ``raw``, compute features and store it for ``condition``
    (:func:`prepare_upload` then :func:`store_prepared`; the arguments are theirs). Columns are
    renamed by the saved map ``channel_map_name`` — for a device (``device_id``) that names
    none, by its own saved map — with the entries of ``channel_map`` on top.

    Raises:
        UploadError (422, 404 for an unknown saved map, or 409 when the condition already has
        a recording), naming the file.
    """
    if channel_map_name is None and device_id is not None:
        channel_map_name = device_map_name(db, device_id)
    try:
        mapping = merged_channel_map(db, channel_map_name, channel_map)
    except ChannelMapNotFound as exc:
        raise with_file_name(exc, filename) from None
    _refuse_second(db, condition, filename)  # before parsing: the cheap refusal first
    prepared = prepare_upload(raw, fmt, sample_rate, transient_s=transient_s,
                              channel_map=mapping, filename=filename)
    return store_prepared(db, actor, condition, prepared)


def _refuse_second(db: Session, condition: Condition, filename: str | None) -> None:
    """409 when the condition has a recording, or is a step of a live trial (whose signals the
    trial records itself)."""
    if recording_of(db, condition.id) is not None:
        raise with_file_name(UploadError(
            f"condition {condition.id} already has a recording; recordings are not replaced",
            "condition_id", status=409), filename)
    live = db.scalar(select(Trial.id).join(TrialStep, TrialStep.trial_id == Trial.id).where(
        TrialStep.condition_id == condition.id, Trial.state == "running"))
    if live is not None:
        raise with_file_name(UploadError(
            f"condition {condition.id} is a step of live trial {live}, which records its own "
            "signals", "condition_id", status=409), filename)


def recording_csv(row: Recording) -> str:
    """The stored signals as CSV (header, units row, time column), re-uploadable as is."""
    rec = decode_recording(row.channels, row.n_samples, row.sample_rate, row.data, row.sha256)
    names = ["time", *row.channels]
    matrix = np.column_stack([rec.time] + [rec.channels[n] for n in row.channels])
    out = io.StringIO()
    out.write(",".join(names) + "\n")
    out.write(",".join(CHANNEL_UNITS.get(n, "") for n in names) + "\n")
    fmt = ["%.9g"] + ["%.7g"] * len(row.channels)
    np.savetxt(out, matrix, delimiter=",", fmt=fmt)
    return out.getvalue()


def metadata(row: Recording) -> dict[str, Any]:
    return {"id": row.id, "condition_id": row.condition_id, "source": row.source,
            "sample_rate": row.sample_rate, "n_samples": row.n_samples,
            "duration_s": row.n_samples / row.sample_rate, "channels": row.channels,
            "sha256": row.sha256, "created_at": row.created_at, "features": row.features,
            "transient_s": skip_s_of(row.features) if row.features else None}
