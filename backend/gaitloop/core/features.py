"""Recording → per-phase feature vectors (paper Table II; docs/method.md, section 2).

For each leg and each of the four rated phases we compute 12 statistics over the samples whose
gait index lies in the phase window ``[start, end)`` (``phases.PHASE_WINDOWS``):

==  =====  ======  ====  ========  ======================================
#   joint  signal  unit  feature   name in ``FEATURE_NAMES``
==  =====  ======  ====  ========  ======================================
1   hip    power   W     mean      ``hip_power_mean``
2   hip    angle   rad   min       ``hip_angle_min``
3   hip    angle   rad   max       ``hip_angle_max``
4   hip    angle   rad   range     ``hip_angle_range``  (max − min)
5   hip    torque  N·m   mean      ``hip_torque_mean``
6   hip    torque  N²m²  variance  ``hip_torque_var``   (population, ddof = 0)
7–12  the same six for the knee
==  =====  ======  ====  ========  ======================================

Conventions (documented in docs/method.md):

* The first ``skip_s`` seconds (default 15 s, paper Appendix) are transient and ignored.
* A gait cycle of a leg runs from one falling edge of that leg's gait index to the next; the
  partial cycles before the first and after the last falling edge are dropped. The left leg's
  clock is ``(GI + 50) mod 100`` unless ``gait_index_left`` is recorded.
* Each statistic is computed per complete cycle inside the window and then averaged over the
  cycles (so ``range`` is the mean per-cycle range and ``variance`` the mean within-cycle
  variance). A cycle with no sample in a window does not contribute to that window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .phases import PHASE_WINDOWS, PHASES, Phase
from .signals import SIDES, Recording, RecordingError, channel_name

__all__ = [
    "DEFAULT_SKIP_S",
    "FEATURE_NAMES",
    "N_FEATURES",
    "FeatureSet",
    "extract_features",
]

DEFAULT_SKIP_S = 15.0

FEATURE_NAMES: tuple[str, ...] = tuple(
    f"{joint}_{name}"
    for joint in ("hip", "knee")
    for name in (
        "power_mean",
        "angle_min",
        "angle_max",
        "angle_range",
        "torque_mean",
        "torque_var",
    )
)
N_FEATURES = len(FEATURE_NAMES)
_FALL = -50.0  # a fall of the gait index by more than half a period is a cycle boundary


@dataclass(frozen=True)
class FeatureSet:
    """Features of one recording.

    Attributes:
        per_leg: array (2, 4, 12): [side in SIDES order (left, right), phase in PHASES order,
            feature in FEATURE_NAMES order], physical units of Table II.
        n_cycles: number of complete gait cycles used per side, in SIDES order.
    """

    per_leg: np.ndarray
    n_cycles: tuple[int, ...]

    def mean_legs(self) -> np.ndarray:
        """The symmetric feature matrix (4, 12): mean of the two legs, PHASES order."""
        return self.per_leg.mean(axis=0)

    def leg(self, side: str) -> np.ndarray:
        """The (4, 12) features of one leg (``"left"`` or ``"right"``)."""
        if side not in SIDES:
            raise ValueError(f"unknown side {side!r}; expected one of {SIDES}")
        return self.per_leg[SIDES.index(side)]

    def as_dict(self) -> dict[str, dict[str, float]]:
        """{phase code: {feature name: value}} of the mean of the legs (JSON friendly)."""
        m = self.mean_legs()
        return {
            p.value: {f: float(m[i, j]) for j, f in enumerate(FEATURE_NAMES)}
            for i, p in enumerate(PHASES)
        }


def _cycle_labels(gi: np.ndarray, side: str) -> tuple[np.ndarray, int]:
    """Per-sample index of the complete cycle it belongs to (−1 outside), and the count."""
    starts = np.flatnonzero(np.diff(gi) < _FALL) + 1
    if starts.size < 2:
        raise RecordingError(
            f"no complete gait cycle of the {side} leg after the transient: found "
            f"{starts.size} cycle boundary(ies), need at least 2",
            channel="gait_index",
        )
    labels = np.full(gi.shape[0], -1, dtype=np.int64)
    # cumulative count of boundaries passed; samples before the first / from the last are partial
    passed = np.searchsorted(starts, np.arange(gi.shape[0]), side="right")
    inside = (passed >= 1) & (passed < starts.size)
    labels[inside] = passed[inside] - 1
    return labels, int(starts.size - 1)


def _window_stats(
    values: dict[str, np.ndarray], labels: np.ndarray, mask: np.ndarray, phase: Phase, side: str
) -> np.ndarray:
    """The 12 features of one phase window, averaged over cycles (see module docstring)."""
    sel = np.flatnonzero(mask)
    if sel.size == 0:
        raise RecordingError(
            f"no sample of the {side} leg falls in the {phase.value} window "
            f"{PHASE_WINDOWS[phase]} % of any complete cycle (sample rate too low?)",
            channel="gait_index",
        )
    lab = labels[sel]
    # selected samples are in time order, so cycle labels are non-decreasing: segment them
    seg_start = np.flatnonzero(np.concatenate(([True], lab[1:] != lab[:-1])))
    counts = np.diff(np.concatenate((seg_start, [sel.size]))).astype(float)
    out = np.empty(N_FEATURES)
    for j, joint in enumerate(("hip", "knee")):
        power = values[channel_name(joint, "power", side)][sel]
        angle = values[channel_name(joint, "angle", side)][sel]
        torque = values[channel_name(joint, "torque", side)][sel]
        p_mean = np.add.reduceat(power, seg_start) / counts
        a_min = np.minimum.reduceat(angle, seg_start)
        a_max = np.maximum.reduceat(angle, seg_start)
        t_mean = np.add.reduceat(torque, seg_start) / counts
        t_dev = torque - np.repeat(t_mean, counts.astype(np.int64))
        t_var = np.add.reduceat(t_dev * t_dev, seg_start) / counts
        out[6 * j : 6 * j + 6] = (
            p_mean.mean(),
            a_min.mean(),
            a_max.mean(),
            (a_max - a_min).mean(),
            t_mean.mean(),
            t_var.mean(),
        )
    return out


def extract_features(recording: Recording, skip_s: float = DEFAULT_SKIP_S) -> FeatureSet:
    """Compute the Table II features of a recording.

    Args:
        recording: the raw recording (validated here; power channels are completed as
            torque × angular velocity when absent).
        skip_s: seconds of transient at the start to ignore (≥ 0).

    Returns:
        A :class:`FeatureSet`; ``.mean_legs()`` is the (4, 12) matrix used by the method.

    Raises:
        RecordingError: invalid recording (see ``Recording.validated``), a recording not longer
            than ``skip_s``, no complete gait cycle after the transient, or a phase window
            without samples.
        ValueError: negative or non-finite ``skip_s``.
    """
    if not np.isfinite(skip_s) or skip_s < 0:
        raise ValueError(f"skip_s must be a finite number ≥ 0 s, got {skip_s!r}")
    rec = recording.validated()
    start = int(np.searchsorted(rec.time, skip_s - 1e-9))
    if start >= rec.n_samples:
        raise RecordingError(
            f"recording lasts {rec.time[-1]:g} s, not longer than the {skip_s:g} s transient",
            channel="time",
        )
    values = {k: v[start:] for k, v in rec.channels.items()}
    per_leg = np.empty((len(SIDES), len(PHASES), N_FEATURES))
    n_cycles = []
    for s, side in enumerate(SIDES):
        gi = rec.gait_index_for(side)[start:]
        labels, n = _cycle_labels(gi, side)
        n_cycles.append(n)
        valid = labels >= 0
        for p, phase in enumerate(PHASES):
            lo, hi = PHASE_WINDOWS[phase]
            mask = valid & (gi >= lo) & (gi < hi)
            per_leg[s, p] = _window_stats(values, labels, mask, phase, side)
    return FeatureSet(per_leg=per_leg, n_cycles=tuple(n_cycles))
