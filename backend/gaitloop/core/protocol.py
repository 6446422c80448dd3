"""The paper's protocol in one place: walk timing, the strategy names, and why a strategy stops.

Timing (paper Appendix): after every change of the settings the subject needs about 15 s to
reach steady walking (the transient); the therapists then rate the four phases over about 60 s of
walking. The simulator walks exactly this, and a live trial measures exactly this window
(transient, then the rated window), so a strategy sees the same features in both.

Strategies: every name a trial, a model version or ``simulate trials`` may carry. ``forward`` is
the one that ships (the default); ``paper`` is the paper's law, kept as the reference for
replication and A/B studies; ``mean_reversion`` and ``random`` are baselines that also run live;
``heuristic``, ``oracle`` and ``oracle_jump`` exist only in the simulator (they read what a
virtual therapist notices, or the hidden optimum).

Stop reasons: :class:`~gaitloop.core.recommendation.Recommendation` ``reason`` of a stop, with
the words the clinician reads on the card and in the timeline.
"""

from __future__ import annotations

from types import MappingProxyType

__all__ = [
    "DEFAULT_STRATEGY",
    "LIVE_STRATEGIES",
    "RATED_S",
    "READS_RATINGS",
    "SIMULATOR_STRATEGIES",
    "STOP_REASONS",
    "STRATEGY_LABELS",
    "TRANSIENT_S",
    "WALK_S",
]

TRANSIENT_S: float = 15.0
"""Seconds from a change of the settings to steady walking (paper Appendix)."""

RATED_S: float = 60.0
"""Seconds of steady walking that the therapists rate and that the features are taken from."""

WALK_S: float = TRANSIENT_S + RATED_S
"""One measured walk: transient, then the rated window."""

DEFAULT_STRATEGY: str = "forward"

STRATEGY_LABELS: MappingProxyType[str, str] = MappingProxyType({
    "forward": "forward sensitivity",
    "paper": "the paper's law (reference)",
    "mean_reversion": "baseline: mean reversion",
    "random": "baseline: random",
    "heuristic": "therapists' rules (Table VI)",
    "oracle": "oracle (hidden optimum, one step)",
    "oracle_jump": "oracle (hidden optimum, forward's moves)",
})

LIVE_STRATEGIES: tuple[str, ...] = ("forward", "paper", "mean_reversion", "random")
"""Strategies a live trial may run (they need nothing the clinic does not have)."""

SIMULATOR_STRATEGIES: tuple[str, ...] = ("heuristic", "oracle", "oracle_jump")
"""Baselines that read the virtual therapist's observations or the hidden optimum."""

READS_RATINGS: frozenset[str] = frozenset({"forward"})
"""Strategies that read the current walk's ratings: a live trial asks them only once the walk is
rated (as the simulator does), or when the clinician asks for a recommendation without ratings."""

STOP_REASONS: MappingProxyType[str, tuple[str, str]] = MappingProxyType({
    "converged": (
        "Stop: physiological gait reached",
        "The model predicts no further improvement from any single change.",
    ),
    "rated_physiological": (
        "Stop: all four phases rated 3",
        "The therapist rated every phase of this walk physiological.",
    ),
    "no_improvement": (
        "Stop: no further improvement expected",
        "The last adaptations did not raise the ratings sum above its best value so far.",
    ),
    "blocked": (
        "Stop: no allowed change left",
        "The change the strategy wants is outside the device range, the subject's safety bounds "
        "or a locked setting.",
    ),
})
"""Stop reason → (headline, explanation) as the clinician reads them."""

assert set(LIVE_STRATEGIES) | set(SIMULATOR_STRATEGIES) == set(STRATEGY_LABELS)
assert READS_RATINGS <= set(LIVE_STRATEGIES) and DEFAULT_STRATEGY in LIVE_STRATEGIES
