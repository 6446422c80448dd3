"""A robot recording: named channels sampled at a fixed rate (docs/data-formats.md, "Channels").

Channels (SI units, per leg ``left`` / ``right``):

=====================  ======  ==========================================================
name                   unit    meaning
=====================  ======  ==========================================================
``gait_index``         %       the robot's gait phase clock, a sawtooth 0 → 100 per stride,
                               referring to the right leg; the left leg runs half a period
                               later: GI_left = (GI + 50) mod 100
``hip_angle_<side>``   rad     hip flexion (+) / extension (−)
``hip_torque_<side>``  N·m     actuator torque at the hip, flexion +
``hip_power_<side>``   W       hip joint power; torque × angular velocity when not provided
``knee_angle_<side>``  rad     knee flexion (+)
``knee_torque_<side>`` N·m     actuator torque at the knee, flexion +
``knee_power_<side>``  W       knee joint power
=====================  ======  ==========================================================

An optional ``time`` channel (s) must start at 0 (within one sample) and increase strictly; when
absent, time is i / sample_rate. An optional ``gait_index_left`` overrides the left leg's clock.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import cast

import numpy as np

__all__ = [
    "CHANNEL_UNITS",
    "JOINTS",
    "PLOT_CHANNELS",
    "POWER_CHANNELS",
    "REQUIRED_CHANNELS",
    "SIDES",
    "SIGNALS",
    "Recording",
    "RecordingError",
    "channel_name",
    "plot_payload",
]

SIDES: tuple[str, ...] = ("left", "right")
JOINTS: tuple[str, ...] = ("hip", "knee")
SIGNALS: tuple[str, ...] = ("angle", "torque", "power")
MIN_SAMPLE_RATE_HZ = 100.0


def channel_name(joint: str, signal: str, side: str) -> str:
    """The channel name for one joint signal of one leg, e.g. ``hip_angle_left``."""
    return f"{joint}_{signal}_{side}"


POWER_CHANNELS: tuple[str, ...] = tuple(
    channel_name(j, "power", s) for s in SIDES for j in JOINTS
)
REQUIRED_CHANNELS: tuple[str, ...] = ("gait_index",) + tuple(
    channel_name(j, sig, s) for s in SIDES for j in JOINTS for sig in ("angle", "torque")
)
CHANNEL_UNITS: dict[str, str] = {"time": "s", "gait_index": "%", "gait_index_left": "%"}
for _s in SIDES:
    for _j in JOINTS:
        CHANNEL_UNITS[channel_name(_j, "angle", _s)] = "rad"
        CHANNEL_UNITS[channel_name(_j, "torque", _s)] = "N·m"
        CHANNEL_UNITS[channel_name(_j, "power", _s)] = "W"
KNOWN_CHANNELS: frozenset[str] = frozenset(CHANNEL_UNITS)

# Plausible magnitude of each joint signal (SI units). Generous: the Lokomat's largest settings
# move the hip by ±59/2 + 10 deg and the knee by up to 85 deg, and joint moments and powers in
# walking stay below ~150 N·m and ~500 W (Winter, Biomechanics and Motor Control of Human
# Movement, 4th ed., 2009, ch. 5); a value beyond these is a unit or scaling error, e.g. degrees
# labelled rad (57.3 for 1 rad) or N·mm labelled N·m.
PLAUSIBLE_LIMITS: dict[str, float] = {"angle": math.pi, "torque": 1000.0, "power": 10000.0}


class RecordingError(ValueError):
    """A recording that cannot be used, with the channel and sample index where it fails."""

    def __init__(self, message: str, channel: str | None = None, index: int | None = None) -> None:
        super().__init__(message)
        self.channel = channel
        self.index = index


@dataclass(frozen=True)
class Recording:
    """Synchronised robot signals.

    Attributes:
        sample_rate: samples per second (Hz), at least 100.
        channels: channel name → float64 array of shape (n_samples,). Power channels are added
            by :meth:`validated` when missing.
        time: sample times in seconds, shape (n_samples,), from 0.
    """

    sample_rate: float
    channels: Mapping[str, np.ndarray]
    # None (the default): taken from a "time" channel, else derived from the sample rate
    time: np.ndarray = field(default=cast(np.ndarray, None))

    def __post_init__(self) -> None:
        chans = {k: np.asarray(v, dtype=float).reshape(-1) for k, v in self.channels.items()}
        t = self.time
        if t is None and "time" in chans:
            t = chans.pop("time")
        n = len(next(iter(chans.values()))) if chans else 0
        if t is None:
            t = np.arange(n) / float(self.sample_rate) if self.sample_rate > 0 else np.zeros(n)
        object.__setattr__(self, "channels", chans)
        object.__setattr__(self, "time", np.asarray(t, dtype=float).reshape(-1))

    @property
    def n_samples(self) -> int:
        return int(self.time.shape[0])

    @property
    def duration_s(self) -> float:
        return self.n_samples / float(self.sample_rate)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.channels[name]

    def gait_index_for(self, side: str) -> np.ndarray:
        """The gait-index clock (%) of one leg (the left leg runs half a period later)."""
        gi = self.channels["gait_index"]
        if side == "right":
            return gi
        if "gait_index_left" in self.channels:
            return self.channels["gait_index_left"]
        return np.mod(gi + 50.0, 100.0)

    def validated(self) -> Recording:
        """Check every rule below and return a recording with power channels completed.

        Rules: sample rate ≥ 100 Hz; all required channels present; no unknown channels; every
        channel as long as time; all values finite; joint angles, torques and powers within
        :data:`PLAUSIBLE_LIMITS`; time starting at 0 and strictly increasing
        at the stated rate (±1 %); gait index within [0, 100] and a sawtooth (rises within a
        stride, falls by more than half a period only at stride boundaries).

        Raises:
            RecordingError naming the channel and the first offending sample.
        """
        if not np.isfinite(self.sample_rate) or self.sample_rate < MIN_SAMPLE_RATE_HZ:
            raise RecordingError(
                f"sample rate {self.sample_rate!r} Hz is below the minimum of "
                f"{MIN_SAMPLE_RATE_HZ:g} Hz",
                channel="sample_rate",
            )
        missing = [c for c in REQUIRED_CHANNELS if c not in self.channels]
        if missing:
            raise RecordingError(f"missing channel(s): {', '.join(missing)}", channel=missing[0])
        unknown = sorted(set(self.channels) - KNOWN_CHANNELS)
        if unknown:
            raise RecordingError(f"unknown channel {unknown[0]!r}", channel=unknown[0])
        n = self.n_samples
        if n < 2:
            raise RecordingError("a recording needs at least two samples", channel="time")
        for name, values in self.channels.items():
            if values.shape != (n,):
                raise RecordingError(
                    f"channel {name} has {values.shape[0]} samples, time has {n}", channel=name
                )
            bad = np.flatnonzero(~np.isfinite(values))
            if bad.size:
                raise RecordingError(
                    f"channel {name} has a non-finite value at sample {int(bad[0])}",
                    channel=name,
                    index=int(bad[0]),
                )
        self._check_plausible()
        self._check_time()
        for gi_name in ("gait_index", "gait_index_left"):
            if gi_name in self.channels:
                _check_sawtooth(self.channels[gi_name], gi_name)
        chans = dict(self.channels)
        dt = 1.0 / self.sample_rate
        for side in SIDES:
            for joint in JOINTS:
                p = channel_name(joint, "power", side)
                if p not in chans:
                    omega = np.gradient(chans[channel_name(joint, "angle", side)], dt)
                    chans[p] = chans[channel_name(joint, "torque", side)] * omega
        return Recording(self.sample_rate, chans, self.time)

    def _check_plausible(self) -> None:
        for name, values in self.channels.items():
            signal = name.split("_")[1] if name.count("_") == 2 else None
            limit = PLAUSIBLE_LIMITS.get(signal or "")
            if limit is None:
                continue
            bad = np.flatnonzero(np.abs(values) > limit)
            if bad.size:
                i = int(bad[0])
                unit = CHANNEL_UNITS[name]
                hint = (" (a file in degrees must declare them: a [deg] unit)" if signal == "angle"
                        else " (check the unit: N·mm or mW must be declared)")
                raise RecordingError(
                    f"channel {name} is {values[i]:g} {unit} at sample {i}, beyond the "
                    f"plausible ±{limit:g} {unit} of a joint {signal}{hint}", channel=name, index=i)

    def _check_time(self) -> None:
        t = self.time
        bad = np.flatnonzero(~np.isfinite(t))
        if bad.size:
            raise RecordingError(
                f"time has a non-finite value at sample {int(bad[0])}", "time", int(bad[0])
            )
        dt = np.diff(t)
        nonpos = np.flatnonzero(dt <= 0)
        if nonpos.size:
            i = int(nonpos[0]) + 1
            raise RecordingError(f"time does not increase at sample {i}", channel="time", index=i)
        period = 1.0 / self.sample_rate
        if abs(t[0]) > period:
            raise RecordingError(f"time must start at 0 s, starts at {t[0]:g} s", "time", 0)
        off = np.flatnonzero(np.abs(dt - period) > 0.01 * period + 1e-9)
        if off.size:
            i = int(off[0]) + 1
            raise RecordingError(
                f"time step at sample {i} is {dt[i - 1]:g} s, expected {period:g} s "
                f"for {self.sample_rate:g} Hz",
                channel="time",
                index=i,
            )

    def slice_time(self, start_s: float, end_s: float | None = None) -> Recording:
        """Samples with start_s ≤ t < end_s, time re-based to 0."""
        mask = self.time >= start_s
        if end_s is not None:
            mask &= self.time < end_s
        idx = np.flatnonzero(mask)
        t0 = self.time[idx[0]] if idx.size else 0.0
        return Recording(
            self.sample_rate,
            {k: v[idx] for k, v in self.channels.items()},
            self.time[idx] - t0,
        )


def _check_sawtooth(gi: np.ndarray, name: str) -> None:
    out = np.flatnonzero((gi < 0.0) | (gi > 100.0))
    if out.size:
        i = int(out[0])
        raise RecordingError(
            f"{name} must lie in [0, 100] %, sample {i} is {gi[i]:g}", channel=name, index=i
        )
    d = np.diff(gi)
    # A stride boundary is a fall of more than half a period; any other fall beyond a small
    # tolerance (sensor jitter) means the signal is not a sawtooth.
    backwards = np.flatnonzero((d < -1.0) & (d > -50.0))
    if backwards.size:
        i = int(backwards[0]) + 1
        raise RecordingError(
            f"{name} is not a sawtooth: it falls from {gi[i - 1]:g} to {gi[i]:g} at sample {i}",
            channel=name,
            index=i,
        )
    # Slow falls below the stride's running maximum (e.g. a triangle wave falling by less than
    # the jitter tolerance per sample) are not a sawtooth either.
    stride = np.concatenate(([0], np.cumsum(d < -50.0)))
    lifted = gi + 1000.0 * stride
    drawdown = np.maximum.accumulate(lifted) - lifted
    slow = np.flatnonzero(drawdown > 1.0)
    if slow.size:
        i = int(slow[0])
        raise RecordingError(
            f"{name} is not a sawtooth: it falls to {gi[i]:g} at sample {i}, more than 1 % "
            "below its maximum within the stride",
            channel=name,
            index=i,
        )
    big_rise = np.flatnonzero(d > 50.0)
    if big_rise.size:
        i = int(big_rise[0]) + 1
        raise RecordingError(
            f"{name} is not a sawtooth: it jumps from {gi[i - 1]:g} to {gi[i]:g} at sample {i}",
            channel=name,
            index=i,
        )


PLOT_CHANNELS: tuple[str, ...] = ("gait_index",) + tuple(
    channel_name(j, "angle", s) for s in SIDES for j in JOINTS
)


def plot_payload(
    channels: Mapping[str, np.ndarray], sample_rate: float, plot_hz: float = 25.0
) -> dict[str, object]:
    """A chunk of signals decimated for a live plot: gait index (%) and joint angles in degrees.

    Returns ``{"rate_hz": float, "gait_index": [...], "<joint>_angle_<side>": [...]}`` with every
    ``round(sample_rate / plot_hz)``-th sample (plain decimation: the display needs no more).
    """
    every = max(1, int(round(sample_rate / plot_hz)))
    out: dict[str, object] = {"rate_hz": sample_rate / every}
    for name in PLOT_CHANNELS:
        values = np.asarray(channels[name][::every], dtype=float)
        if name != "gait_index":
            values = np.degrees(values)
        out[name] = [round(float(v), 2) for v in values]
    return out
