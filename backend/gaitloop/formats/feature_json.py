"""How features are stored in ``recordings.features`` (JSON) and read back as arrays.

Layout::

    {"names": [12 feature names], "phases": ["HS", "MS", "TO", "MSW"],
     "mean": {"HS": {name: value, ...}, ...},            # mean of the legs (the paper's case)
     "per_leg": {"left": {"HS": {...}, ...}, "right": {...}},
     "n_cycles": {"left": int, "right": int}, "skip_s": float}

Values are in the physical units of Table II (see ``gaitloop.core.features``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gaitloop.core.features import FEATURE_NAMES, FeatureSet
from gaitloop.core.phases import PHASES
from gaitloop.core.signals import SIDES

__all__ = ["features_to_json", "leg_matrix", "mean_matrix", "skip_s_of"]


def _matrix_to_dict(m: np.ndarray) -> dict[str, dict[str, float]]:
    return {
        p.value: {f: float(m[i, j]) for j, f in enumerate(FEATURE_NAMES)}
        for i, p in enumerate(PHASES)
    }


def _dict_to_matrix(d: dict[str, dict[str, float]]) -> np.ndarray:
    try:
        return np.array([[float(d[p.value][f]) for f in FEATURE_NAMES] for p in PHASES])
    except KeyError as exc:
        raise ValueError(f"stored features lack {exc.args[0]!r}") from None


def features_to_json(fs: FeatureSet, skip_s: float) -> dict[str, Any]:
    """The stored layout of ``fs``; ``skip_s`` is the transient (s) left out before the features
    were taken (an upload's ``transient_s``), kept so that readers know what the values cover."""
    return {
        "names": list(FEATURE_NAMES),
        "phases": [p.value for p in PHASES],
        "mean": _matrix_to_dict(fs.mean_legs()),
        "per_leg": {s: _matrix_to_dict(fs.leg(s)) for s in SIDES},
        "n_cycles": {s: int(n) for s, n in zip(SIDES, fs.n_cycles, strict=True)},
        "skip_s": float(skip_s),
    }


def mean_matrix(stored: dict[str, Any]) -> np.ndarray:
    """The (4, 12) mean-of-legs features, PHASES × FEATURE_NAMES order."""
    return _dict_to_matrix(stored["mean"])


def leg_matrix(stored: dict[str, Any], side: str) -> np.ndarray:
    return _dict_to_matrix(stored["per_leg"][side])


def skip_s_of(stored: dict[str, Any]) -> float | None:
    """The transient (s) the stored features were taken after; None for layouts without it."""
    value = stored.get("skip_s")
    return None if value is None else float(value)
