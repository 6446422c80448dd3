"""What every recommendation strategy exchanges: the step context in, one recommendation out.

* :class:`StepContext` — the current measurement, settings, constraints, ratings and history;
* :class:`Recommendation` — one setting one grid step up or down, or stop, with the scores,
  predicted rewards, strategy, model version, reason and confidence behind it;
* :class:`Visit` — an earlier measured state of the same trial;
* :class:`Recommender` — the protocol of a strategy (``recommend(ctx) -> Recommendation``).

Re-exported by :mod:`gaitloop.core.control`, where the shared step choice lives.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .phases import PHASES
from .settings import SETTING_KEYS

__all__ = ["Bounds", "Recommendation", "Recommender", "StepContext", "Visit"]

Bounds = Mapping[str, tuple[float, float]]


@dataclass(frozen=True)
class Recommendation:
    """One recommended adaptation (or stop).

    Attributes:
        setting: key of the setting to change, or None when stopping.
        direction: +1 (increase one step), −1 (decrease), 0 (stop).
        stop: True when the strategy recommends no further change.
        delta: (7,) the strategy's signed scores per setting; for the paper law the normalised
            Δs̃ of eq. (6).
        current: (7,) physical settings now.
        proposed: (7,) physical settings after the recommended step (= current when stopping).
        predicted_rewards: (4,) r_j(x_j) per phase in PHASES order (NaN if the strategy has no
            reward model).
        strategy: the strategy's name.
        model_version: version of the trained model used, if any.
        reason: "step", or why the strategy stops: a key of
            :data:`gaitloop.core.protocol.STOP_REASONS` ("converged", "blocked", and for
            ``forward`` also "rated_physiological" and "no_improvement").
        confidence: share of ensemble members agreeing with this setting and direction (or
            with stopping), 0..1; None when the strategy has no ensemble.
        unsure: True when ``confidence`` is below the strategy's threshold: still a step, shown
            to the clinician as a question rather than a confident step; None without an
            ensemble.
    """

    setting: str | None
    direction: int
    stop: bool
    delta: np.ndarray
    current: np.ndarray
    proposed: np.ndarray
    predicted_rewards: np.ndarray = field(default_factory=lambda: np.full(len(PHASES), np.nan))
    strategy: str = "paper"
    model_version: str | None = None
    reason: str = "step"
    confidence: float | None = None
    unsure: bool | None = None

    @property
    def from_value(self) -> float | None:
        """Physical value of the chosen setting now (None when stopping)."""
        return None if self.setting is None else float(self.current[SETTING_KEYS.index(self.setting)])

    @property
    def to_value(self) -> float | None:
        """Physical value proposed for the chosen setting (None when stopping)."""
        return None if self.setting is None else float(self.proposed[SETTING_KEYS.index(self.setting)])

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (arrays as lists, settings by key)."""
        return {
            "setting": self.setting,
            "direction": int(self.direction),
            "stop": bool(self.stop),
            "reason": self.reason,
            "from": self.from_value,
            "to": self.to_value,
            "delta": dict(zip(SETTING_KEYS, map(float, self.delta), strict=True)),
            "current": dict(zip(SETTING_KEYS, map(float, self.current), strict=True)),
            "proposed": dict(zip(SETTING_KEYS, map(float, self.proposed), strict=True)),
            "predicted_rewards": {
                p.value: float(v) for p, v in zip(PHASES, self.predicted_rewards, strict=True)
            },
            "strategy": self.strategy,
            "model_version": self.model_version,
            "confidence": None if self.confidence is None else float(self.confidence),
            "unsure": None if self.unsure is None else bool(self.unsure),
        }


@dataclass(frozen=True)
class Visit:
    """One earlier measured state of the same trial.

    Attributes:
        settings: (7,) physical settings walked.
        ratings: (4,) the therapist's phase ratings 1..3 (PHASES order), None if not rated.
        features: (4, 12) raw features of that measurement, None if not kept.
    """

    settings: np.ndarray
    ratings: np.ndarray | None = None
    features: np.ndarray | None = None


@dataclass(frozen=True)
class StepContext:
    """What a strategy sees at one step of a trial.

    Attributes:
        features: (4, 12) raw (unscaled) features of the current measurement, PHASES order.
        settings: (7,) physical settings now, SETTINGS order.
        locked: keys the clinician does not allow to change.
        bounds: per-key subject safety bounds (lo, hi) in physical units.
        step_index: 0 for the first recommendation of a trial.
        observations: optional named observations (e.g. therapist notes scored 0..1) for
            strategies that use them (heuristic baselines); the paper law ignores them.
        ratings: (4,) the therapist's ratings 1..3 of the current measurement (PHASES order),
            None when not (yet) rated.
        history: the trial's earlier measured states, oldest first, without the current one
            (empty for a first step or a caller that does not keep them; strategies that use it
            must work without it).
        height_m: the subject's recorded height (m), None when unknown.
        mass_kg: the subject's recorded body mass (kg), None when unknown (strategies that use
            them — the forward strategy's IPG estimate — must work without them).
    """

    features: np.ndarray
    settings: np.ndarray
    locked: frozenset[str] = frozenset()
    bounds: Bounds | None = None
    step_index: int = 0
    observations: Mapping[str, float] | None = None
    ratings: np.ndarray | None = None
    history: tuple[Visit, ...] = ()
    height_m: float | None = None
    mass_kg: float | None = None


@runtime_checkable
class Recommender(Protocol):
    """A recommendation strategy: measurement + settings + constraints → one step or stop."""

    name: str

    def recommend(self, ctx: StepContext) -> Recommendation: ...
