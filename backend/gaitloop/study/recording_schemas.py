"""Schemas of recordings (the signals themselves are downloaded as CSV)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, Field

from gaitloop.web.schemas import RowId, UTCTime

__all__ = ["ChannelMapIn", "ChannelMapOut", "RecordingOut"]


class RecordingOut(BaseModel):
    id: int
    condition_id: int
    source: str = Field(description="upload | device | simulator")
    sample_rate: float
    n_samples: int
    duration_s: float
    channels: list[str] = Field(description="stored channel names (time is i / sample_rate)")
    sha256: str = Field(description="SHA-256 of the uncompressed float32 signal matrix")
    created_at: UTCTime
    features: dict[str, Any] | None = Field(
        description="Table II features: mean of legs and per leg, per phase (feature_store)")
    transient_s: float | None = Field(
        None, description="s at the start left out of the features (features.skip_s)")


class ChannelMapIn(BaseModel):
    """A channel map to save: ``{file column: gaitloop channel}`` (``""`` ignores a column)."""

    name: str = Field(min_length=1, max_length=64, description="unique; uploads name it")
    scope: Literal["device", "site"] = Field(description="one device's files, or the site's")
    device_id: RowId | None = Field(None, description="the device's service-token id (scope device)")
    mapping: dict[str, str] = Field(description="{file column: channel}, e.g. {\"HipL\": "
                                                "\"hip_angle_left\"}")


class ChannelMapOut(BaseModel):
    id: int
    name: str
    scope: str
    device_id: int | None
    mapping: dict[str, str]
    created_at: UTCTime
