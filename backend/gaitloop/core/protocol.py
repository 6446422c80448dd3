"""The paper's protocol in one place: walk timing, the strategy names, why a strategy stops, the
data-collection sets (Table VIII) and the test scenarios with the therapists' rules (Table VI).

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

Table VIII: the 32 data-collection sets, deviations from each subject's initial physiological
gait (IPG) in physical units, BWS in % of body weight. The simulator walks them on virtual
subjects (``gaitloop.sim.protocols``) and the clinic's planner on real ones
(``gaitloop.study.protocol_plans``).

Table VI: the ten test scenarios of the closed-loop study, each with the observations it shows,
the therapists' rule for it and its initial deviation from the IPG. A scenario's deviation is the
inverse of the rule (the rule moves the setting back towards the physiological region);
magnitudes are in grid steps for angles, speeds and orthosis speed and in % of body weight for
BWS (Table VIII magnitudes, because a few 5-kg steps barely change the gait), chosen so that each
scenario shows its listed observations on the simulator (checked in tests/sim).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

from .settings import SETTING_KEYS

__all__ = [
    "DEFAULT_STRATEGY",
    "HEURISTIC_RULES",
    "LIVE_STRATEGIES",
    "OBSERVATION_LABELS",
    "RATED_S",
    "READS_RATINGS",
    "SCENARIOS",
    "SIMULATOR_STRATEGIES",
    "STOP_REASONS",
    "STRATEGY_LABELS",
    "TABLE_VIII",
    "TRANSIENT_S",
    "WALK_S",
    "ProtocolSet",
    "Scenario",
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
        ("The change the strategy wants is outside the device range, the subject's safety "
         "bounds or a locked setting."),
    ),
})
"""Stop reason → (headline, explanation) as the clinician reads them."""

assert set(LIVE_STRATEGIES) | set(SIMULATOR_STRATEGIES) == set(STRATEGY_LABELS)
assert READS_RATINGS <= set(LIVE_STRATEGIES) and DEFAULT_STRATEGY in LIVE_STRATEGIES


# --- Table VIII: the data-collection sets --------------------------------------------------------


@dataclass(frozen=True)
class ProtocolSet:
    """One row of Table VIII.

    Attributes:
        index: 1..32 (set 1 is the IPG itself).
        group: the setting(s) it varies, e.g. ``"speed"`` or ``"hip_rom+hip_offset"``.
        deviation: setting key → deviation from the IPG (physical units; BWS in % of body
            weight); empty for the IPG.
    """

    index: int
    group: str
    deviation: dict[str, float]


TABLE_VIII: tuple[ProtocolSet, ...] = tuple(
    ProtocolSet(i + 1, g, d)
    for i, (g, d) in enumerate(
        [
            ("initial", {}),
            ("speed", {"speed": 0.5}),
            ("speed", {"speed": 1.0}),
            ("speed", {"speed": -0.5}),
            ("speed", {"speed": -1.0}),
            ("orthosis_speed", {"orthosis_speed": 0.03}),
            ("orthosis_speed", {"orthosis_speed": 0.05}),
            ("orthosis_speed", {"orthosis_speed": -0.03}),
            ("orthosis_speed", {"orthosis_speed": -0.05}),
            ("bws", {"bws": 15.0}),
            ("bws", {"bws": 30.0}),
            ("bws", {"bws": -15.0}),
            ("bws", {"bws": -30.0}),
            ("hip_rom", {"hip_rom": 6.0}),
            ("hip_rom", {"hip_rom": 12.0}),
            ("hip_rom", {"hip_rom": -6.0}),
            ("hip_rom", {"hip_rom": -12.0}),
            ("hip_rom+hip_offset", {"hip_rom": 12.0, "hip_offset": -3.0}),
            ("hip_rom+hip_offset", {"hip_rom": 12.0, "hip_offset": 3.0}),
            ("hip_rom+hip_offset", {"hip_rom": -12.0, "hip_offset": -3.0}),
            ("hip_rom+hip_offset", {"hip_rom": -12.0, "hip_offset": 3.0}),
            ("hip_offset", {"hip_offset": 4.0}),
            ("hip_offset", {"hip_offset": 8.0}),
            ("hip_offset", {"hip_offset": -5.0}),
            ("knee_rom", {"knee_rom": 6.0}),
            ("knee_rom", {"knee_rom": 12.0}),
            ("knee_rom", {"knee_rom": -9.0}),
            ("knee_rom", {"knee_rom": -15.0}),
            ("knee_rom+knee_offset", {"knee_rom": 15.0, "knee_offset": 6.0}),
            ("knee_rom+knee_offset", {"knee_rom": 21.0, "knee_offset": 6.0}),
            ("knee_offset", {"knee_offset": 4.0}),
            ("knee_offset", {"knee_offset": 8.0}),
        ]
    )
)
"""The 32 sets in the paper's order."""


# --- Table VI: observations, the therapists' rules, the test scenarios ---------------------------

OBSERVATION_LABELS: MappingProxyType[str, str] = MappingProxyType({
    "limited_clearance": "Limited foot clearance",
    "short_steps": "Short steps",
    "foot_dragging": "Foot dragging",
    "large_steps": "Large steps",
    "late_heel_strike": "Late heel strike",
    "early_heel_strike": "Early heel strike",
    "hip_extension": "Hip extension",
    "bouncing": "Bouncing",
    "foot_slipping": "Foot slipping",
    "knee_buckling": "Knee buckling",
})
"""Table VI, left column: observation name → what the therapist sees."""

HEURISTIC_RULES: MappingProxyType[str, tuple[tuple[str, int], ...]] = MappingProxyType({
    "limited_clearance": (("knee_rom", 1),),
    "short_steps": (("hip_rom", 1), ("speed", 1)),
    "foot_dragging": (("speed", -1), ("orthosis_speed", 1)),
    "large_steps": (("hip_rom", -1),),
    "late_heel_strike": (("hip_offset", -1), ("hip_rom", -1)),
    "early_heel_strike": (("hip_offset", 1), ("speed", 1)),
    "hip_extension": (("hip_offset", 1), ("hip_rom", 1)),
    "bouncing": (("bws", -1), ("speed", -1)),
    "foot_slipping": (("orthosis_speed", -1), ("knee_rom", -1)),
    "knee_buckling": (("bws", 1), ("knee_rom", 1)),
})
"""Table VI, right column: observation → the therapists' rule as (setting key, direction ±1),
in the order they try them."""


@dataclass(frozen=True)
class Scenario:
    """A Table VI test scenario.

    Attributes:
        number: 1..10.
        title: the scenario as the paper names it.
        observations: the observations it shows (keys of :data:`OBSERVATION_LABELS`).
        rule: the therapists' expected adaptations (setting key, direction ±1).
        deviation: the initial deviation from the IPG (physical units; BWS in % of body weight).
    """

    number: int
    title: str
    observations: tuple[str, ...]
    rule: tuple[tuple[str, int], ...]
    deviation: dict[str, float]


SCENARIOS: tuple[Scenario, ...] = (
    Scenario(1, "Limited foot clearance, foot dropping", ("limited_clearance",),
             (("knee_rom", 1),), {"knee_rom": -18.0}),
    Scenario(2, "Short steps", ("short_steps",),
             (("hip_rom", 1), ("speed", 1)), {"hip_rom": -15.0, "speed": -0.6}),
    Scenario(3, "Foot dragging", ("foot_dragging",),
             (("speed", -1), ("orthosis_speed", 1)), {"speed": 0.4, "orthosis_speed": -0.04}),
    Scenario(4, "Large steps, late heel strike", ("large_steps", "late_heel_strike"),
             (("hip_rom", -1), ("hip_offset", -1)), {"hip_rom": 6.0, "hip_offset": 5.0}),
    Scenario(5, "Short steps, hip extension", ("short_steps", "hip_extension"),
             (("hip_rom", 1), ("hip_offset", 1)), {"hip_rom": -12.0, "hip_offset": -4.0}),
    Scenario(6, "Bouncing", ("bouncing",),
             (("speed", -1), ("bws", -1)), {"speed": 0.3, "bws": 30.0}),
    Scenario(7, "Foot slipping", ("foot_slipping",),
             (("knee_rom", -1), ("orthosis_speed", -1)), {"knee_rom": 9.0, "orthosis_speed": 0.09}),
    Scenario(8, "Knee buckling", ("knee_buckling",),
             (("knee_rom", 1), ("bws", 1)), {"knee_rom": -3.0, "bws": -35.0}),
    Scenario(9, "Large steps, early heel strike", ("large_steps", "early_heel_strike"),
             (("hip_rom", -1), ("hip_offset", 1), ("speed", 1)),
             {"hip_rom": 6.0, "hip_offset": -4.0, "speed": -0.2}),
    Scenario(10, "Large steps, late heel strike, foot slipping",
             ("large_steps", "late_heel_strike", "foot_slipping"),
             (("hip_rom", -1), ("hip_offset", -1), ("knee_rom", -1), ("orthosis_speed", -1)),
             {"hip_rom": 6.0, "hip_offset": 4.0, "knee_rom": 6.0, "orthosis_speed": 0.03}),
)
"""The ten scenarios in the paper's order (``SCENARIOS[n - 1].number == n``)."""

assert set(HEURISTIC_RULES) == set(OBSERVATION_LABELS)
assert all(k in SETTING_KEYS for ps in TABLE_VIII for k in ps.deviation)
assert all(k in SETTING_KEYS for sc in SCENARIOS for k in sc.deviation)
assert all(k in SETTING_KEYS for rule in HEURISTIC_RULES.values() for k, _ in rule)
assert all(o in OBSERVATION_LABELS for sc in SCENARIOS for o in sc.observations)
assert [sc.number for sc in SCENARIOS] == list(range(1, len(SCENARIOS) + 1))
