"""The A → B → A share (sim.steadiness) and the tuning grid parser."""

from __future__ import annotations

import numpy as np
import pytest

from gaitloop.sim.steadiness import abab_share, has_abab
from gaitloop.sim.trials import TrialResult, TrialStep
from gaitloop.sim.tuning import parse_grid


def _trial(*values: tuple[float, float]) -> TrialResult:
    steps = []
    for i, (a, b) in enumerate(values):
        u = np.zeros(7)
        u[0], u[6] = a, b
        steps.append(TrialStep(i, u, np.array([2, 2, 2, 2]), False, 1.0))
    return TrialResult("S", 1, "x", steps)


def test_a_move_back_to_the_value_two_visits_before_counts() -> None:
    assert has_abab(_trial((40, 25), (40, 15), (40, 25)))          # BWS 25 → 15 → 25
    assert not has_abab(_trial((40, 25), (40, 15), (40, 5)))       # onwards
    assert not has_abab(_trial((40, 25), (45, 25), (45, 15)))      # another setting moved
    assert not has_abab(_trial((40, 25), (45, 25), (45, 15), (40, 15)))  # back after two moves
    assert not has_abab(_trial((40, 25), (40, 25)))
    assert has_abab(_trial((40, 25), (45, 25), (45, 15), (45, 25)))


def test_the_share_is_over_trials() -> None:
    yes, no = _trial((1, 0), (2, 0), (1, 0)), _trial((1, 0), (2, 0), (3, 0))
    assert abab_share([yes, no, no, no]) == 25.0 and abab_share([]) is None


def test_the_grid() -> None:
    assert parse_grid("patience=none,3,4") == ("patience", [None, 3, 4])
    assert parse_grid("target_tol=0.5,1") == ("target_tol", [0.5, 1])
    for bad in ("patience", "patience=", "nosuch=1"):
        with pytest.raises(ValueError):
            parse_grid(bad)
