"""How a Recording is stored: channels × samples as little-endian float32, zlib-compressed, with
the SHA-256 of the uncompressed bytes (checked on every read).

Time is not stored: a validated recording is uniformly sampled from 0, so t = i / sample_rate
(float32 could not hold long time axes to the validator's 1 % step tolerance anyway)."""

from __future__ import annotations

import hashlib
import zlib
from dataclasses import dataclass

import numpy as np

from gaitloop.core.signals import Recording

__all__ = ["COMPRESSION_LEVEL", "ChecksumError", "EncodedRecording", "decode_recording",
           "encode_recording"]

# zlib level 1 (was 6): a 45 s, 13-channel virtual-Lokomat measurement (468 kB of float32) takes
# 13.7 ms instead of 16.4 ms for 0.871 instead of 0.865 of its size; smooth synthetic signals
# 2.5 instead of 5.0 ms, 0.175 instead of 0.170 (docs/performance.md). Every level decodes alike.
COMPRESSION_LEVEL = 1


class ChecksumError(ValueError):
    """Stored signal data does not match its checksum."""


@dataclass(frozen=True)
class EncodedRecording:
    channels: list[str]  # storage order (sorted names)
    n_samples: int
    sample_rate: float
    data: bytes  # zlib(float32 little-endian, channel-major)
    sha256: str


def encode_recording(rec: Recording, level: int = COMPRESSION_LEVEL) -> EncodedRecording:
    names = sorted(rec.channels)
    matrix = np.array([rec.channels[n] for n in names], dtype="<f4")  # (channels, samples)
    raw = matrix.tobytes(order="C")
    return EncodedRecording(
        channels=names,
        n_samples=rec.n_samples,
        sample_rate=float(rec.sample_rate),
        data=zlib.compress(raw, level),
        sha256=hashlib.sha256(raw).hexdigest(),
    )


def decode_recording(
    channels: list[str], n_samples: int, sample_rate: float, data: bytes, sha256: str
) -> Recording:
    raw = zlib.decompress(data)
    if hashlib.sha256(raw).hexdigest() != sha256:
        raise ChecksumError("recording data does not match its SHA-256 checksum")
    matrix = np.frombuffer(raw, dtype="<f4").reshape(len(channels), n_samples).astype(float)
    return Recording(sample_rate, {name: matrix[i] for i, name in enumerate(channels)})
