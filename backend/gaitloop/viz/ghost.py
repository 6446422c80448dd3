"""Gait cycles for the viewer: the measured mean cycle and the expected one after a change.

A :class:`Cycle` holds the four joint angles (deg) as functions of the robot's gait index
(the right-leg clock, %), sampled on a periodic grid, so the ghost walks in step with the live
legs. Two sources of the *expected* cycle under a recommendation's proposed settings:

* **simulator** (virtual trials): the virtual Lokomat walks the trial's virtual body under the
  proposed settings in steady state; its mean cycle is the ghost.
* **steady-state model** (external devices): the measured mean cycle, shifted per phase by the
  angle-feature change that the steady-state model (eq. 7, s̃ ≈ Mx + c) associates with the
  recommended one-step change: the minimum-norm Δx with M Δx = Δs̃ (Δs̃ = the step on the chosen
  setting, range-normalised), unscaled to degrees. The shift of each phase window is the mean
  change of that joint's angle min and max; between window centres it is interpolated
  periodically. It is a linear model's estimate, not a simulation, and the viewer says so.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gaitloop.core.features import FEATURE_NAMES
from gaitloop.core.phases import PHASE_WINDOWS, PHASES
from gaitloop.core.settings import SETTING_KEYS, SETTINGS, as_array
from gaitloop.sim.plant import VirtualLokomat

__all__ = [
    "CHANNELS",
    "SOURCE_MODEL",
    "SOURCE_NOTES",
    "SOURCE_SIMULATOR",
    "Cycle",
    "mean_cycle",
    "model_ghost",
    "simulated_cycle",
]

CHANNELS = ("hip_angle_left", "knee_angle_left", "hip_angle_right", "knee_angle_right")
SOURCE_SIMULATOR = "simulator"
SOURCE_MODEL = "steady-state model"
SOURCE_NOTES = {
    SOURCE_SIMULATOR: "Ghost: the virtual Lokomat walking this subject under the proposed "
                      "settings (simulated).",
    SOURCE_MODEL: "Ghost: estimated from the steady-state model's predicted feature change "
                  "(linear estimate, not a measurement).",
}


@dataclass(frozen=True)
class Cycle:
    """Joint angles (deg) over one gait-index period on ``gi`` (bin centres, %)."""

    gi: np.ndarray
    angles: dict[str, np.ndarray]
    source: str = "measured"
    settings: dict[str, float] | None = None
    meta: dict = field(default_factory=dict)

    def at(self, gi: float) -> dict[str, float]:
        """Angles at gait index ``gi`` (periodic linear interpolation)."""
        g = float(gi) % 100.0
        return {k: float(np.interp(g, self.gi, v, period=100.0)) for k, v in self.angles.items()}

    def shifted(self, offsets: dict[str, np.ndarray], **kw) -> Cycle:
        return Cycle(self.gi, {k: v + offsets.get(k, 0.0) for k, v in self.angles.items()}, **kw)


def mean_cycle(gi: np.ndarray, angles: dict[str, np.ndarray], bins: int = 50,
               min_coverage: float = 0.6) -> Cycle | None:
    """Bin samples by gait index and average; empty bins are interpolated periodically.

    Returns None when fewer than ``min_coverage`` of the bins hold a sample (too little data).
    """
    gi = np.mod(np.asarray(gi, dtype=float), 100.0)
    if gi.size == 0:
        return None
    idx = np.minimum((gi / 100.0 * bins).astype(int), bins - 1)
    count = np.bincount(idx, minlength=bins).astype(float)
    have = count > 0
    if have.mean() < min_coverage:
        return None
    centres = (np.arange(bins) + 0.5) * 100.0 / bins
    out = {}
    for k, v in angles.items():
        s = np.bincount(idx, weights=np.asarray(v, dtype=float), minlength=bins)
        m = np.where(have, s / np.maximum(count, 1.0), np.nan)
        out[k] = np.interp(centres, centres[have], m[have], period=100.0)
    return Cycle(centres, out)


def simulated_cycle(body, settings: dict[str, float], seed: int = 7, strides: int = 4,
                    bins: int = 50) -> Cycle:
    """The virtual Lokomat's steady-state mean cycle for ``body`` (a :class:`gaitloop.sim.
    subjects.Subject`) under physical ``settings``."""

    u = as_array(settings)
    plant = VirtualLokomat(body, u, seed=seed, start_steady=True)
    period_s = 1.0 / max(float(u[SETTING_KEYS.index("orthosis_speed")]), 0.05)
    rec = plant.record(strides * period_s)
    ch = rec.channels
    cyc = mean_cycle(ch["gait_index"], {k: np.degrees(ch[k]) for k in CHANNELS}, bins=bins)
    assert cyc is not None  # several full strides always cover every bin
    return Cycle(cyc.gi, cyc.angles, SOURCE_SIMULATOR, dict(settings))


def _phase_offsets(delta_deg: np.ndarray, gi_leg: np.ndarray) -> np.ndarray:
    """Periodic interpolation of per-phase shifts (PHASES order) placed at window centres."""
    centres = np.array([(PHASE_WINDOWS[p][0] + PHASE_WINDOWS[p][1]) / 2 for p in PHASES])
    order = np.argsort(centres)
    return np.interp(gi_leg, centres[order], delta_deg[order], period=100.0)


def model_ghost(current: Cycle, model, recommendation: dict) -> Cycle | None:
    """The measured cycle shifted by the steady-state model's feature change for the
    recommended step (see module docstring); None for a stop or without a setting."""
    key = recommendation.get("setting")
    if recommendation.get("stop") or key is None or key not in SETTING_KEYS:
        return None
    k = SETTING_KEYS.index(key)
    spec = SETTINGS[k]
    ds = (float(recommendation["to"]) - float(recommendation["from"])) / (spec.hi - spec.lo)
    M = np.asarray(model.steady_state.M, dtype=float)  # (7, 48)
    target = np.zeros(M.shape[0])
    target[k] = ds
    dx_scaled, *_ = np.linalg.lstsq(M, target, rcond=None)
    std = np.asarray(model.scaler.std, dtype=float).reshape(len(PHASES), len(FEATURE_NAMES))
    dx = dx_scaled.reshape(std.shape) * std  # raw units (rad for angles)
    offsets = {}
    for joint in ("hip", "knee"):
        lo = FEATURE_NAMES.index(f"{joint}_angle_min")
        hi = FEATURE_NAMES.index(f"{joint}_angle_max")
        per_phase = np.degrees(0.5 * (dx[:, lo] + dx[:, hi]))
        for side in ("left", "right"):
            gi_leg = current.gi if side == "right" else np.mod(current.gi + 50.0, 100.0)
            offsets[f"{joint}_angle_{side}"] = _phase_offsets(per_phase, gi_leg)
    proposed = recommendation.get("proposed")
    return current.shifted(offsets, source=SOURCE_MODEL,
                           settings=dict(proposed) if isinstance(proposed, dict) else None,
                           meta={"per_phase_shift_deg": {
                               j: float(np.max(np.abs(offsets[f"{j}_angle_right"])))
                               for j in ("hip", "knee")}})
