"""The virtual therapist's part of a closed-loop trial, in the order ``simulate trials`` plays it.

Per measured walk: watch the walk and rate its four phases; note what is seen (Table VI
observations, for the strategies that read them); answer the recommendation with ✓ / ✗ / ?. At a
stop the therapist watches the final settings once more before judging (the paper's therapists
kept the subject walking while deciding).

:func:`gaitloop.sim.trials.run_trial` and a scripted rater of a live trial (which posts the same
ratings and answers through the API) use this one class, so both draw the same random numbers in
the same order and a live virtual trial can replay a simulated one exactly. It is a
:class:`gaitloop.core.runner.Rater`, the rater of the core's closed loop.
"""

from __future__ import annotations

import numpy as np

from .subjects import Subject
from .therapist import VirtualTherapist, WalkView, is_physiological, view_walk

__all__ = ["OBSERVATION_THRESHOLD", "TrialTherapist"]

# A therapist reports an observation to the strategies from 0.8 s_o (it rates a phase below 3 from
# about D ≈ 1, i.e. before any single fault is obvious).
OBSERVATION_THRESHOLD = 0.8


class TrialTherapist:
    """One virtual therapist watching one subject through a trial (a core ``Rater``).

    Args:
        subject: the virtual subject on the treadmill.
        therapist: the rater (its own generator: judgement noise).
        walk_rng: the generator of what each walk shows (stride-to-stride variation).
    """

    def __init__(self, subject: Subject, therapist: VirtualTherapist,
                 walk_rng: np.random.Generator) -> None:
        self.subject, self.therapist, self.walk_rng = subject, therapist, walk_rng
        self._view: WalkView | None = None
        self._settings: np.ndarray | None = None

    def rate(self, settings: np.ndarray) -> np.ndarray:
        """Watch a walk at ``settings`` (7,) and rate its phases: (4,) ints 1..3, PHASES order."""
        self._settings = np.asarray(settings, dtype=float).copy()
        self._view = view_walk(self.subject, self._settings, self.walk_rng)
        return self.therapist.rate(self._view)

    def observations(self) -> dict[str, float]:
        """Table VI observation → salience 0..1 of the walk just rated."""
        return self.therapist.observation_salience(self._walk(), OBSERVATION_THRESHOLD)

    def respond(self, setting: str, direction: int) -> str:
        """✓ / ✗ / ? ("agree", "disagree", "unsure") to a recommended change of the walk just
        rated."""
        assert self._settings is not None
        return self.therapist.respond(self.subject, self._settings, self._walk(), setting,
                                      direction)

    def judge_final(self) -> bool:
        """At a stop: watch the same settings once more; True when all four phases are rated 3."""
        assert self._settings is not None
        return is_physiological(self.therapist.rate(view_walk(self.subject, self._settings,
                                                              self.walk_rng)))

    def _walk(self) -> WalkView:
        if self._view is None:
            raise RuntimeError("rate a walk first")
        return self._view
