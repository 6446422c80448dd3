"""The virtual therapist: per-phase ratings, responses to recommendations, physiological judgement.

Ratings follow the paper's scale (§IV-B): 1 safe but not physiological, 2 safe, not entirely
physiological, 3 safe and physiological. The latent badness of phase p is

    y_p = D_p·exp(ω_{r,p}) + b_r + ε_{r,bout} + ε_{r,p},   ε_{r,p} ~ N(0, (σ_a + σ_m·D_p)²·h_p²)

with D_p the phase deviation of the walk (:mod:`gaitloop.sim.observables`), ω the rater's phase
emphasis, b the rater's threshold bias, ε_{r,bout} the rater's impression of this bout, and a
heteroscedastic judgement noise (an obviously normal gait is judged consistently, an ambiguous one
is not); h_p = 1.15 for the hip-dominated phases HS and TO (hip items are judged less reliably,
Visual Gait Assessment Scale 2008). r = 3 if y < 1, 2 if y < 2.5, else 1. The walk itself varies
from bout to bout (``WalkView``), shared by all raters watching it.

Calibration targets (Krebs et al. 1985, Eastlack et al. 1991, Mackey et al. 2003): two
raters agree exactly on ~2/3 of ratings with linear weighted κ ≈ 0.4–0.6. Checked in tests/sim.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitloop.core.settings import SETTINGS

from .observables import Observables, observation_strengths, observe
from .protocols import HEURISTIC_RULES
from .subjects import Subject

__all__ = [
    "RaterProfile",
    "Response",
    "VirtualTherapist",
    "WalkView",
    "is_physiological",
    "sample_raters",
    "view_walk",
]

Response = str  # "agree" | "disagree" | "unsure"
_PHASE_NOISE = np.array([1.15, 1.0, 1.15, 1.0])  # HS, MS, TO, MSW


@dataclass(frozen=True)
class RaterProfile:
    """A therapist's systematic traits.

    Attributes:
        name: label, e.g. "T1".
        bias: threshold bias b_r (latent units; + = stricter).
        emphasis: per-phase log-emphasis ω_{r,p}, shape (4,).
        experience: noise scale (0.8 expert … 1.2 novice).
    """

    name: str
    bias: float
    emphasis: np.ndarray
    experience: float = 1.0


def sample_raters(n: int, rng: np.random.Generator) -> list[RaterProfile]:
    """Draw ``n`` rater profiles: b ~ N(0, 0.2²), ω ~ N(0, 0.2²), experience ~ U(0.9, 1.1)."""
    return [
        RaterProfile(
            f"T{i + 1}",
            float(rng.normal(0.0, 0.2)),
            rng.normal(0.0, 0.2, size=4),
            float(rng.uniform(0.9, 1.1)),
        )
        for i in range(n)
    ]


@dataclass(frozen=True)
class WalkView:
    """What is there to be seen in one bout: the observables and the bout's phase deviations
    (the steady-state deviation times the bout's stride-to-stride appearance), shape (4,)."""

    observables: Observables
    deviation: np.ndarray


def view_walk(subject: Subject, settings: np.ndarray, rng: np.random.Generator) -> WalkView:
    """The walk of ``subject`` at ``settings`` as it appears in one bout."""
    obs = observe(subject, settings)
    d = obs.phase_deviation() * np.exp(rng.normal(0.0, 0.1 * subject.variability)) + np.abs(
        rng.normal(0.0, 0.05, size=4)
    )
    return WalkView(obs, d)


def is_physiological(ratings: np.ndarray) -> bool:
    """The paper's criterion: all four phases rated 3."""
    return bool(np.all(np.asarray(ratings) == 3))


class VirtualTherapist:
    """One virtual therapist with its own profile and random stream.

    Args:
        profile: the rater's systematic traits.
        rng: the therapist's own numpy Generator (judgement noise).
        sigma_a, sigma_m: judgement noise σ = σ_a + σ_m·D (latent units).
        bout_sd: sd of the rater's per-bout impression.
    """

    def __init__(
        self,
        profile: RaterProfile,
        rng: np.random.Generator,
        *,
        sigma_a: float = 0.08,
        sigma_m: float = 0.26,
        bout_sd: float = 0.12,
    ) -> None:
        self.profile = profile
        self.rng = rng
        self.sigma_a, self.sigma_m, self.bout_sd = sigma_a, sigma_m, bout_sd

    @property
    def name(self) -> str:
        return self.profile.name

    def latent(self, view: WalkView) -> np.ndarray:
        """Latent badness y_p, shape (4,)."""
        d = view.deviation
        sigma = (self.sigma_a + self.sigma_m * d) * _PHASE_NOISE * self.profile.experience
        return (
            d * np.exp(self.profile.emphasis)
            + self.profile.bias
            + self.rng.normal(0.0, self.bout_sd * self.profile.experience)
            + self.rng.normal(0.0, 1.0, size=4) * sigma
        )

    def rate(self, view: WalkView) -> np.ndarray:
        """Ratings 1–3 for (HS, MS, TO, MSW), int array (4,)."""
        y = self.latent(view)
        return np.where(y < 1.0, 3, np.where(y < 2.5, 2, 1)).astype(int)

    def observation_salience(self, view: WalkView, threshold: float = 1.5) -> dict[str, float]:
        """Table VI observations this therapist notices (perceived strength ≥ ``threshold``·s_o),
        most salient first, as name → salience in 0..1 (strength / 4 s_o, capped)."""
        st = observation_strengths(view.observables)
        noisy = {k: v * float(np.exp(self.rng.normal(0.0, 0.2))) for k, v in st.items()}
        seen = sorted((k for k, v in noisy.items() if v >= threshold), key=lambda k: -noisy[k])
        return {k: min(1.0, noisy[k] / 4.0) for k in seen}

    def perceived_observations(self, view: WalkView, threshold: float = 1.5) -> tuple[str, ...]:
        """Names of the observations this therapist notices, most salient first."""
        return tuple(self.observation_salience(view, threshold))

    def respond(
        self,
        subject: Subject,
        settings: np.ndarray,
        view: WalkView,
        setting_key: str,
        direction: int,
    ) -> Response:
        """✓/✗/? to the recommendation "change ``setting_key`` by one step in ``direction``".

        Agree when the change is a Table VI rule for something the therapist sees; disagree when
        it is the opposite of such a rule; otherwise judge from experience whether the change
        moves the gait towards physiological (a noisy look-ahead of the total deviation):
        clearly better → agree, clearly worse → disagree, else unsure.
        """
        seen = self.perceived_observations(view)
        rules = {r for obs in seen for r in HEURISTIC_RULES[obs]}
        if (setting_key, direction) in rules:
            return "agree"
        if (setting_key, -direction) in rules:
            return "disagree"
        i = [sp.key for sp in SETTINGS].index(setting_key)
        moved = np.array(settings, dtype=float)
        moved[i] = SETTINGS[i].quantise(moved[i] + SETTINGS[i].step * direction)
        now = float(np.sum(observe(subject, settings).phase_deviation()))
        after = float(np.sum(observe(subject, moved).phase_deviation()))
        change = after - now + self.rng.normal(0.0, 0.4)
        if change < -0.4:
            return "agree"
        if change > 0.4:
            return "disagree"
        return "unsure"
