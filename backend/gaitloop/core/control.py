"""The control law (paper eq. 6, §IV-D), one-step selection, and the strategy interface.

Paper law, on scaled features x_j (4 phases × 12) and normalised settings s̃::

    g  = [W_j x_j + w_j]_j  stacked in PHASES order (48,)
    Δs̃ = M (α g + x) + c − s̃                                     (7,)

Δs̃ is already range-normalised (s̃ = (s − lo)/(hi − lo)), so the paper's selection
k* = argmax_k |Δs^k / (s̄^k − s̲^k)| is argmax_k |Δs̃_k|. Selection rule, implemented
by :func:`choose_step` and shared by every strategy:

1. candidates are the settings not locked by the clinician whose one-grid-step move in the
   direction sign(score) stays inside the device range and the subject's safety bounds;
2. among candidates with |score| > threshold (β for the paper law), take the largest |score|;
   a blocked setting is skipped and the next largest taken;
3. if there is none, the recommendation is *stop*; ``reason`` says ``"converged"`` when every
   unlocked setting has |score| ≤ threshold (the paper's physiological-gait criterion) and
   ``"blocked"`` when some unlocked setting wanted to move but could not.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from .phases import PHASES
from .recommendation import Bounds, Recommendation, Recommender, StepContext, Visit
from .reward import RewardModel
from .settings import N_SETTINGS, SETTING_KEYS, SETTINGS, SettingsError, as_array, normalise
from .steady_state import SteadyStateModel

__all__ = [
    "Recommendation",
    "Recommender",
    "StepContext",
    "Visit",
    "choose_step",
    "control_delta",
    "effective_range",
    "feasible_step",
    "recommend",
    "step_recommendation",
]

def _locked_set(locked: Iterable[str]) -> frozenset[str]:
    keys = frozenset(locked)
    unknown = sorted(keys - set(SETTING_KEYS))
    if unknown:
        raise SettingsError(f"cannot lock unknown setting {unknown[0]!r}", unknown[0])
    return keys


def effective_range(key: str, bounds: Bounds | None = None) -> tuple[float, float]:
    """Device range of ``key`` narrowed by the subject's bounds (physical units)."""
    spec = SETTINGS[SETTING_KEYS.index(key)]
    lo, hi = spec.lo, spec.hi
    if bounds and key in bounds:
        b_lo, b_hi = bounds[key]
        if not (np.isfinite(b_lo) and np.isfinite(b_hi)) or b_lo > b_hi:
            raise SettingsError(f"{key}: invalid safety bounds ({b_lo!r}, {b_hi!r})", key)
        lo, hi = max(lo, float(b_lo)), min(hi, float(b_hi))
    return lo, hi


def feasible_step(
    key: str,
    direction: int,
    settings: Mapping[str, float] | Sequence[float] | np.ndarray,
    *,
    locked: Iterable[str] = (),
    bounds: Bounds | None = None,
) -> float | None:
    """The value one recommendation step (``SettingSpec.step``) from the current value of ``key``
    in ``direction`` (±1), or None when the setting is locked or the step would leave the device
    range / safety bounds. A current value between grid points (a body-weight support set to
    0.1 kg) moves by the full step too."""
    if direction not in (1, -1):
        raise ValueError(f"direction must be +1 or -1, got {direction!r}")
    if key not in SETTING_KEYS:
        raise SettingsError(f"unknown setting {key!r}", key)
    if key in _locked_set(locked):
        return None
    spec = SETTINGS[SETTING_KEYS.index(key)]
    current = float(as_array(settings)[SETTING_KEYS.index(key)])
    target = round(current + direction * spec.step, spec.decimals + 2)
    lo, hi = effective_range(key, bounds)
    tol = 1e-9 * max(1.0, abs(target))
    if target < lo - tol or target > hi + tol:
        return None
    return target


def _one_step(
    current: np.ndarray,
    options: Sequence[tuple[str, int]],
    *,
    locked: Iterable[str],
    bounds: Bounds | None,
    strategy: str,
    delta: np.ndarray | None,
    predicted_rewards: np.ndarray | None,
    model_version: str | None,
) -> Recommendation:
    """First feasible (key, direction) of ``options`` as a step, else a stop (see callers)."""
    d = np.zeros(N_SETTINGS) if delta is None else np.asarray(delta, dtype=float)
    pr = np.full(len(PHASES), np.nan) if predicted_rewards is None else np.asarray(predicted_rewards)
    common: dict[str, Any] = {
        "delta": d,
        "current": current,
        "predicted_rewards": pr,
        "strategy": strategy,
        "model_version": model_version,
    }
    for k, dirn in options:
        target = feasible_step(k, int(dirn), current, locked=locked, bounds=bounds)
        if target is not None:
            proposed = current.copy()
            proposed[SETTING_KEYS.index(k)] = target
            return Recommendation(k, int(dirn), False, proposed=proposed, reason="step", **common)
    reason = "converged" if not options else "blocked"
    return Recommendation(None, 0, True, proposed=current.copy(), reason=reason, **common)


def step_recommendation(
    ctx: StepContext,
    key: str | None,
    direction: int,
    *,
    fallbacks: Sequence[tuple[str, int]] = (),
    strategy: str = "",
    delta: np.ndarray | None = None,
    predicted_rewards: np.ndarray | None = None,
    model_version: str | None = None,
) -> Recommendation:
    """A valid one-step Recommendation for (key, direction) under ``ctx``'s locks and bounds.

    Tries (key, direction), then each (key, direction) of ``fallbacks`` in order; the first that
    is not locked and whose one-grid-step move stays inside the device range and the subject's
    bounds becomes the step (``proposed`` differs from ``current`` in that setting only).

    * ``key=None`` and no fallbacks → stop with reason ``"converged"`` (nothing to do).
    * nothing feasible → stop with reason ``"blocked"``.

    This is the helper baselines (heuristic, oracle) use so that they obey exactly the same
    constraints as the paper law.

    Args:
        ctx: settings (physical, 7), ``locked`` and ``bounds`` are read from it.
        key, direction: the preferred step (direction ±1; ignored when key is None).
        delta: the strategy's per-setting scores (7,) to carry along (zeros if omitted).
        predicted_rewards: (4,) to carry along (NaN if omitted).
    """
    options = ([(key, int(direction))] if key is not None else []) + list(fallbacks)
    return _one_step(
        as_array(ctx.settings),
        options,
        locked=ctx.locked,
        bounds=ctx.bounds,
        strategy=strategy,
        delta=delta,
        predicted_rewards=predicted_rewards,
        model_version=model_version,
    )


def choose_step(
    scores_by_setting: Mapping[str, float] | Sequence[float] | np.ndarray,
    settings: Mapping[str, float] | Sequence[float] | np.ndarray,
    *,
    locked: Iterable[str] = (),
    bounds: Bounds | None = None,
    threshold: float = 0.0,
    strategy: str = "",
    predicted_rewards: np.ndarray | None = None,
    model_version: str | None = None,
) -> Recommendation:
    """Pick the single step with the largest |score| that is allowed (module docstring rules).

    Args:
        scores_by_setting: signed desire to move each setting (7 values in SETTINGS order or a
            mapping by key; missing keys score 0), in range-normalised units for the paper law.
        threshold: |score| ≤ threshold never moves (β for the paper law).
    """
    if isinstance(scores_by_setting, Mapping):
        unknown = [k for k in scores_by_setting if k not in SETTING_KEYS]
        if unknown:
            raise SettingsError(f"unknown setting {unknown[0]!r}", unknown[0])
        scores = np.array([float(scores_by_setting.get(k, 0.0)) for k in SETTING_KEYS])
    else:
        scores = np.asarray(scores_by_setting, dtype=float).reshape(-1)
        if scores.shape != (N_SETTINGS,):
            raise ValueError(f"expected {N_SETTINGS} scores, got shape {scores.shape}")
    if not np.all(np.isfinite(scores)):
        raise ValueError("scores contain NaN or inf")
    lock = _locked_set(locked)
    order = np.argsort(-np.abs(scores), kind="stable")
    wanted = [
        (SETTING_KEYS[k], 1 if scores[k] > 0 else -1)
        for k in order
        if abs(scores[k]) > threshold and SETTING_KEYS[k] not in lock
    ]
    return _one_step(
        as_array(settings),
        wanted,
        locked=lock,
        bounds=bounds,
        strategy=strategy,
        delta=scores,
        predicted_rewards=predicted_rewards,
        model_version=model_version,
    )


def control_delta(
    rewards: Sequence[RewardModel],
    steady_state: SteadyStateModel,
    x_phases: np.ndarray,
    settings: Mapping[str, float] | Sequence[float] | np.ndarray,
    *,
    alpha: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (6): (Δs̃ (7,), predicted rewards (4,)) for scaled x_phases (4, 12)."""
    x = np.asarray(x_phases, dtype=float)
    if len(rewards) != len(PHASES):
        raise ValueError(f"need {len(PHASES)} reward models (PHASES order), got {len(rewards)}")
    n = rewards[0].n_features
    if x.shape != (len(PHASES), n):
        raise ValueError(f"x_phases must have shape ({len(PHASES)}, {n}), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("x_phases contains NaN or inf")
    if not (np.isfinite(alpha) and alpha > 0):
        raise ValueError(f"alpha must be a finite number > 0, got {alpha!r}")
    g = np.stack([rm.gradient(x[j]) for j, rm in enumerate(rewards)])
    r = np.array([rm.value(x[j]) for j, rm in enumerate(rewards)])
    target = steady_state.M @ (alpha * g + x).reshape(-1) + steady_state.intercept
    return target - normalise(settings), r


def recommend(
    rewards: Sequence[RewardModel],
    steady_state: SteadyStateModel,
    x_phases: np.ndarray,
    settings: Mapping[str, float] | Sequence[float] | np.ndarray,
    *,
    alpha: float,
    beta: float,
    locked: Iterable[str] = (),
    bounds: Bounds | None = None,
    model_version: str | None = None,
) -> Recommendation:
    """The paper's recommendation: eq. (6), then :func:`choose_step` with threshold β.

    Args:
        rewards: 4 RewardModels in PHASES order.
        steady_state: the fitted M, c.
        x_phases: (4, 12) scaled features.
        settings: physical settings now (mapping by key or 7 values).
        alpha: gain α > 0.
        beta: stopping threshold β ≥ 0 on |Δs̃_k*| (range-normalised).
        locked: setting keys that must not change.
        bounds: subject safety bounds per key (physical).
    """
    if not (np.isfinite(beta) and beta >= 0):
        raise ValueError(f"beta must be a finite number ≥ 0, got {beta!r}")
    delta, r = control_delta(rewards, steady_state, x_phases, settings, alpha=alpha)
    return choose_step(
        delta,
        settings,
        locked=locked,
        bounds=bounds,
        threshold=beta,
        strategy="paper",
        predicted_rewards=r,
        model_version=model_version,
    )

