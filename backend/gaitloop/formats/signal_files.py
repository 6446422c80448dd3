"""The export's signal files: one Eurobench-style CSV per recorded condition, both ways.

Format: semicolon-separated; a header row (``time`` then the channels in storage order), a units
row (:data:`gaitloop.core.signals.CHANNEL_UNITS`; ``1`` for unknown channels), then one row per
sample — time in s from 0 (``%.6f``) and the float32 values exactly (``%.9g``). Stored in the zip
as :func:`signal_path` of the export condition number.
"""

from __future__ import annotations

import numpy as np

from gaitloop.core.signals import CHANNEL_UNITS
from gaitloop.core.signals import Recording as SignalRecording
from gaitloop.db.models import Recording
from gaitloop.formats.recording_blob import decode_recording

__all__ = ["read_signal_csv", "signal_csv", "signal_path"]


def signal_path(condition: int) -> str:
    """The zip member of export condition ``condition``'s signal file."""
    return f"signals/condition-{condition:05d}.csv"


def signal_csv(rec_row: Recording) -> str:
    """Eurobench-style signal file: semicolon-separated, header row, units row, one row per
    sample (time in s from 0, then the channels in storage order; float32 values exactly)."""
    rec = decode_recording(rec_row.channels, rec_row.n_samples, rec_row.sample_rate,
                           rec_row.data, rec_row.sha256)
    names = list(rec_row.channels)
    head = (";".join(["time", *names]) + "\n"
            + ";".join([CHANNEL_UNITS.get(n, "1") for n in ["time", *names]]) + "\n")
    t = (np.arange(rec_row.n_samples) / rec_row.sample_rate).tolist()
    cols = [rec.channels[n].astype(np.float32).astype(float).tolist() for n in names]
    # one %-format per row, not per value: ~30 % faster, the same bytes
    row = ";".join(["%.6f"] + ["%.9g"] * len(names))
    return head + "\n".join([row % values for values in zip(t, *cols, strict=True)]) + "\n"


def read_signal_csv(text: str, rate: float) -> SignalRecording:
    """The recording in a signal file (the inverse of :func:`signal_csv`; ``rate`` in Hz comes
    from the condition's row, the time column is not read back)."""
    lines = text.splitlines()
    names = lines[0].split(";")
    data = np.loadtxt(lines[2:], delimiter=";", ndmin=2)
    return SignalRecording(rate, {n: data[:, i] for i, n in enumerate(names) if n != "time"})
