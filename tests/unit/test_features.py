"""Feature extraction on synthetic signals with exactly known window statistics."""

from __future__ import annotations

import numpy as np
import pytest

from gaitloop.core.features import FEATURE_NAMES, extract_features
from gaitloop.core.phases import PHASE_WINDOWS, PHASES
from gaitloop.core.signals import Recording, RecordingError
from tests.unit.helpers import recording_from_gi, sawtooth

RATE = 200.0


def _expected(g_lo: float, g_hi: float, knee: bool, left: bool) -> np.ndarray:
    """Window statistics for the helper's functions on the 0.5 %-grid of gait index values."""
    g = np.arange(0.0, 100.0, 0.5)
    g = g[(g >= g_lo) & (g < g_hi)]
    k = 2.0 if knee else 1.0
    angle = g / 100.0 + (0.1 if knee else 0.0)
    torque = k * (g / 10.0) ** 2 + (1.0 if left else 0.0)
    power = 3.0 - g / 25.0 if knee else g / 50.0 - 1.0
    return np.array(
        [power.mean(), angle.min(), angle.max(), angle.max() - angle.min(), torque.mean(), torque.var()]
    )


def test_exact_window_statistics_over_several_cycles() -> None:
    # 1 s strides at 200 Hz: the gait index walks the 0.5 % grid exactly; 40 s, skip 15 s.
    gi = sawtooth(int(40 * RATE), RATE, 1.0)
    fs = extract_features(recording_from_gi(gi, RATE), skip_s=15.0)
    assert fs.per_leg.shape == (2, 4, 12)
    # 25 s after the transient; the stride starting exactly at 15 s has no visible falling
    # edge inside the kept part, so it counts as partial: 23 complete cycles on the right leg
    assert fs.n_cycles[1] == 23
    for s, left in ((0, True), (1, False)):
        for p, phase in enumerate(PHASES):
            lo, hi = PHASE_WINDOWS[phase]
            exp = np.concatenate([_expected(lo, hi, False, left), _expected(lo, hi, True, left)])
            np.testing.assert_allclose(fs.per_leg[s, p], exp, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fs.mean_legs(), fs.per_leg.mean(axis=0))
    assert set(fs.as_dict()["HS"]) == set(FEATURE_NAMES)


def test_partial_cycles_are_dropped() -> None:
    # Start mid-stride and stop mid-stride; corrupt the partial ends: result must not change.
    gi = sawtooth(int(10.7 * RATE), RATE, 1.0, phase0=60.0)
    rec = recording_from_gi(gi, RATE)
    base = extract_features(rec, skip_s=0.0).per_leg
    chans = dict(rec.channels)
    ends = np.zeros(gi.size, dtype=bool)
    ends[:80] = True  # right leg's partial first cycle (GI 60 → 99.5), boundary at sample 80
    ends[2080:] = True  # partial last cycle after the last boundary
    chans["hip_angle_right"] = np.where(ends, 3.0, chans["hip_angle_right"])
    changed = extract_features(Recording(RATE, chans), skip_s=0.0).per_leg
    np.testing.assert_allclose(changed[1], base[1])


def test_wrap_around_and_left_leg_clock() -> None:
    # Left leg's MSW window (9.5–21.5 % of its clock) is right GI 59.5–71.5 %: check via a
    # signal that is a function of the right clock only.
    gi = sawtooth(int(12 * RATE), RATE, 1.0)
    rec = recording_from_gi(gi, RATE)
    chans = dict(rec.channels)
    chans["hip_angle_left"] = gi / 100.0
    fs = extract_features(Recording(RATE, chans), skip_s=0.0)
    msw = PHASES.index(next(p for p in PHASES if p.value == "MSW"))
    assert fs.leg("left")[msw, FEATURE_NAMES.index("hip_angle_min")] == pytest.approx(0.595)
    assert fs.leg("left")[msw, FEATURE_NAMES.index("hip_angle_max")] == pytest.approx(0.71)  # window end excluded


def test_left_right_averaging() -> None:
    gi = sawtooth(int(8 * RATE), RATE, 1.0)
    fs = extract_features(recording_from_gi(gi, RATE), skip_s=0.0)
    t = FEATURE_NAMES.index("hip_torque_mean")
    # left torques are the right ones + 1 on the same window grid
    assert fs.mean_legs()[0, t] == pytest.approx(fs.leg("right")[0, t] + 0.5)


def _bad(mutate) -> Recording:  # type: ignore[no-untyped-def]
    gi = sawtooth(int(20 * RATE), RATE, 1.0)
    chans = dict(recording_from_gi(gi, RATE).channels)
    return mutate(chans)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda c: Recording(RATE, {**c, "gait_index": np.linspace(0, 99, c["gait_index"].size)}), "no complete gait cycle"),
        (lambda c: Recording(RATE, {**c, "knee_angle_left": np.where(np.arange(c["gait_index"].size) == 3900, np.nan, c["knee_angle_left"])}), "non-finite"),
        (lambda c: Recording(RATE, c, np.r_[0.0, np.arange(1, c["gait_index"].size)[::-1] / RATE][: c["gait_index"].size]), "time"),
        (lambda c: Recording(RATE, {k: v for k, v in c.items() if k != "hip_torque_right"}), "missing channel"),
        (lambda c: Recording(RATE, {**c, "gait_index": 50 + 50 * np.sin(np.arange(c["gait_index"].size) / 40.0)}), "not a sawtooth"),
    ],
    ids=["no-cycle", "nan", "time-not-increasing", "missing-channel", "not-sawtooth"],
)
def test_bad_recordings_raise_clear_errors(mutate, message: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(RecordingError, match=message):
        extract_features(_bad(mutate), skip_s=0.0)


def test_time_not_increasing_names_sample() -> None:
    gi = sawtooth(400, RATE, 1.0)
    c = dict(recording_from_gi(gi, RATE).channels)
    t = np.arange(400) / RATE
    t[200] = t[199]
    with pytest.raises(RecordingError, match="does not increase at sample 200"):
        extract_features(Recording(RATE, c, t), skip_s=0.0)


def test_recording_shorter_than_transient() -> None:
    gi = sawtooth(int(5 * RATE), RATE, 1.0)
    with pytest.raises(RecordingError, match="transient"):
        extract_features(recording_from_gi(gi, RATE), skip_s=15.0)


def test_power_completed_from_torque_and_velocity() -> None:
    gi = sawtooth(int(6 * RATE), RATE, 1.0)
    c = {k: v for k, v in recording_from_gi(gi, RATE).channels.items() if "power" not in k}
    fs = extract_features(Recording(RATE, c), skip_s=0.0)
    assert np.all(np.isfinite(fs.per_leg))


def test_slowly_falling_gait_index_is_not_a_sawtooth() -> None:
    # a triangle wave falls by only 0.5 % per sample: each step is within the jitter tolerance,
    # but the clock runs backwards for half of every period
    n = int(20 * RATE)
    tri = 100.0 * np.abs(((np.arange(n) / 400.0) % 1.0) * 2 - 1)
    c = dict(recording_from_gi(sawtooth(n, RATE, 1.0), RATE).channels)
    c["gait_index"] = tri
    with pytest.raises(RecordingError, match="not a sawtooth"):
        extract_features(Recording(RATE, c), skip_s=0.0)
