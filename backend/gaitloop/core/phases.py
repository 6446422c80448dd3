"""The four rated gait phases and their gait-index windows (paper Fig. 5)."""

from __future__ import annotations

from enum import Enum

__all__ = ["PHASES", "PHASE_CODES", "PHASE_LABELS", "PHASE_WINDOWS", "RATING_MEANINGS", "Phase"]


class Phase(str, Enum):
    """A rated gait phase; the value is the code used in APIs and files."""

    HS = "HS"
    MS = "MS"
    TO = "TO"
    MSW = "MSW"


# Stacking order of the 48-vector x = [x_HS, x_MS, x_TO, x_MSW] (paper §IV-C).
PHASES: tuple[Phase, ...] = (Phase.HS, Phase.MS, Phase.TO, Phase.MSW)
#: Their string codes in the same order, as stored in the database and exports.
PHASE_CODES: tuple[str, ...] = tuple(p.value for p in PHASES)

# Windows in % of one gait-index period, [start, end) (paper Fig. 5).
PHASE_WINDOWS: dict[Phase, tuple[float, float]] = {
    Phase.HS: (34.5, 47.5),
    Phase.MS: (47.5, 65.5),
    Phase.TO: (84.5, 92.5),
    Phase.MSW: (9.5, 21.5),
}

PHASE_LABELS: dict[Phase, str] = {
    Phase.HS: "Heel strike",
    Phase.MS: "Mid-stance",
    Phase.TO: "Toe off",
    Phase.MSW: "Mid-swing",
}

# The paper's scoring criterion (§IV-B).
RATING_MEANINGS: dict[int, str] = {
    1: "Safe, but not physiological",
    2: "Safe, not entirely physiological",
    3: "Safe and physiological",
}
