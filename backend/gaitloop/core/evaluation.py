"""The paper's offline evaluation (§V): Tables III, IV and V on train/validation splits.

Definitions (also in docs/method.md):

* **Table III** (eq. 8): for a phase and its reward model, Δr̄_nm = mean of r(x_i) over the
  validation samples rated n minus the mean over those rated m (the double sum of eq. 8 divided
  by |I_n||I_m| is exactly this difference of means), with *raw* ratings 1..3 for S = 3 and
  S = 2 alike. A pair with an empty group in a split is NaN there. "overall" is the mean over
  the four phases within a split.
* **Table IV** (eq. 9): ē^k = mean over validation conditions of |s̃_i^k − M_k x_i − c_k| in
  normalised units (fraction of the range). "overall" is the mean over the seven settings.
* **Table V**: for each validation *condition* (one row per condition, whatever the number of
  raters), Δs^ex = s^ex − s (physical) against the subject's physiological settings. A setting
  deviates when |Δs^ex_k| exceeds half its grid step. Category and case:

  - no deviating setting → row ``no_adaptation``: C1 if the algorithm stops, C3 if it steps
    (C2 is undefined, reported as NaN);
  - exactly one deviating setting k → row k: C1 if the algorithm changes k towards s^ex,
    C2 if it changes k away from s^ex, C3 if it changes another setting or stops;
  - two or more deviating settings (Table VIII sets 18–21, 29–30) → row ``multiple``: C1 if it
    changes one of them towards s^ex, C2 if it changes one of them away, C3 otherwise.

  Percentages are per row within a split; "overall" pools all validation conditions of the
  split. Rows without samples in a split are NaN there and left out of the mean over splits.

Mean and sd over splits ignore NaN (sd with ddof = 1; NaN with fewer than two values).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from .control import recommend
from .dataset import Dataset
from .phases import PHASES
from .reward import RewardModel
from .settings import SETTING_KEYS, SETTINGS, normalise
from .steady_state import SteadyStateModel

__all__ = [
    "CASES",
    "PAIRS",
    "TABLE5_ROWS",
    "aggregate",
    "make_splits",
    "subject_splits",
    "table3",
    "table4",
    "table5",
    "table5_case",
]

PAIRS: tuple[tuple[int, int], ...] = ((3, 1), (3, 2), (2, 1))
TABLE5_ROWS: tuple[str, ...] = ("no_adaptation",) + SETTING_KEYS + ("multiple",)
CASES: tuple[str, ...] = ("C1", "C2", "C3")
_HALF_STEP = np.array([0.5 * s.step for s in SETTINGS])


def table3(rewards: Sequence[RewardModel], X: np.ndarray, ratings: np.ndarray) -> dict[str, dict[str, float]]:
    """Eq. (8) on one validation set: {phase code | "overall": {"31"|"32"|"21": Δr̄}}.

    Args:
        rewards: 4 models, PHASES order.
        X: scaled validation features (N, 4, 12).
        ratings: raw ratings (N, 4).
    """
    out: dict[str, dict[str, float]] = {}
    for j, (phase, rm) in enumerate(zip(PHASES, rewards, strict=True)):
        r = np.asarray(rm.value(X[:, j]))
        row = {}
        for n, m in PAIRS:
            a, b = r[ratings[:, j] == n], r[ratings[:, j] == m]
            row[f"{n}{m}"] = float(a.mean() - b.mean()) if a.size and b.size else float("nan")
        out[phase.value] = row
    out["overall"] = {
        f"{n}{m}": _nanmean([out[p.value][f"{n}{m}"] for p in PHASES]) for n, m in PAIRS
    }
    return out


def table4(steady: SteadyStateModel, X_stacked: np.ndarray, settings_norm: np.ndarray) -> dict[str, float]:
    """Eq. (9) on one validation set: {setting key | "overall": ē^k} (normalised units)."""
    err = np.abs(settings_norm - steady.predict(X_stacked)).mean(axis=0)
    out = {k: float(e) for k, e in zip(SETTING_KEYS, err, strict=True)}
    out["overall"] = float(err.mean())
    return out


def table5_case(setting: str | None, direction: int, delta_ex: np.ndarray) -> tuple[str, str]:
    """(row, case) of Table V for one sample (rules in the module docstring).

    Args:
        setting, direction: the algorithm's choice (None/0 for stop).
        delta_ex: (7,) s^ex − s in physical units.
    """
    deviating = np.flatnonzero(np.abs(delta_ex) > _HALF_STEP + 1e-9)
    if deviating.size == 0:
        return "no_adaptation", ("C1" if setting is None else "C3")
    row = SETTING_KEYS[int(deviating[0])] if deviating.size == 1 else "multiple"
    if setting is None:
        return row, "C3"
    k = SETTING_KEYS.index(setting)
    if k not in deviating:
        return row, "C3"
    return row, ("C1" if np.sign(delta_ex[k]) == direction else "C2")


def table5(
    rewards: Sequence[RewardModel],
    steady: SteadyStateModel,
    X: np.ndarray,
    settings: np.ndarray,
    physiological: np.ndarray,
    *,
    alpha: float,
    beta: float,
) -> dict[str, dict[str, float]]:
    """Table V on one validation set of conditions: {row | "overall": {"C1","C2","C3": %}}.

    Args:
        X: scaled features (N, 4, 12) of the validation conditions.
        settings: (N, 7) physical settings; physiological: (N, 7) s^ex of each row's subject.
    """
    cases = []
    for i in range(X.shape[0]):
        rec = recommend(rewards, steady, X[i], settings[i], alpha=alpha, beta=beta)
        cases.append(table5_case(rec.setting, rec.direction, physiological[i] - settings[i]))
    return table5_percentages(cases)


def table5_percentages(cases: Iterable[tuple[str, str]]) -> dict[str, dict[str, float]]:
    """Table V percentages from (row, case) pairs of :func:`table5_case`, per row and overall
    (any strategy's recommendations can be scored this way, e.g. the mean-reversion baseline)."""
    counts = {row: dict.fromkeys(CASES, 0) for row in TABLE5_ROWS}
    for row, case in cases:
        counts[row][case] += 1
    out: dict[str, dict[str, float]] = {}
    total = dict.fromkeys(CASES, 0)
    for row, c in counts.items():
        n = sum(c.values())
        out[row] = {k: (100.0 * v / n if n else float("nan")) for k, v in c.items()}
        for k in CASES:
            total[k] += c[k]
    if out["no_adaptation"]["C2"] == 0.0:
        out["no_adaptation"]["C2"] = float("nan")  # undefined for "no adaptation"
    n_all = sum(total.values())
    out["overall"] = {k: (100.0 * v / n_all if n_all else float("nan")) for k, v in total.items()}
    return out


def _nanmean(values: Sequence[float]) -> float:
    arr = np.asarray(values, dtype=float)
    return float(np.nanmean(arr)) if np.any(np.isfinite(arr)) else float("nan")


def aggregate(per_split: Sequence[Any]) -> Any:
    """Nested dicts of floats (one per split) → same nesting with {"mean", "sd", "n"} leaves."""
    first = per_split[0]
    if isinstance(first, Mapping):
        return {k: aggregate([s[k] for s in per_split]) for k in first}
    arr = np.asarray(per_split, dtype=float)
    finite = arr[np.isfinite(arr)]
    return {
        "mean": float(finite.mean()) if finite.size else float("nan"),
        "sd": float(finite.std(ddof=1)) if finite.size > 1 else float("nan"),
        "n": int(finite.size),
    }


def make_splits(
    dataset: Dataset, splits: int, seed: int, val_fraction: float = 0.2
) -> list[tuple[np.ndarray, np.ndarray]]:
    """K random train/validation splits by condition (all rows of a condition on one side).

    Returns:
        [(train_row_indices, validation_row_indices)] × splits, reproducible from ``seed``.
    """
    if splits < 1:
        raise ValueError(f"splits must be ≥ 1, got {splits}")
    if not 0 < val_fraction < 1:
        raise ValueError(f"val_fraction must lie in (0, 1), got {val_fraction}")
    keys = dataset.condition_keys()
    uniq, inverse = np.unique(keys, return_inverse=True)
    n_val = max(1, round(val_fraction * uniq.size))
    if n_val >= uniq.size:
        raise ValueError(f"{uniq.size} conditions are too few to split")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(splits):
        is_val = np.zeros(uniq.size, dtype=bool)
        is_val[rng.choice(uniq.size, n_val, replace=False)] = True
        row_val = is_val[inverse]
        out.append((np.flatnonzero(~row_val), np.flatnonzero(row_val)))
    return out


def subject_splits(
    dataset: Dataset, folds: int, seed: int, repeats: int = 1
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Subject-held-out splits: the subjects are shuffled and cut into ``folds`` groups of
    (nearly) equal size, each group is the validation side once; ``repeats`` reshuffles.

    Returns:
        [(train_row_indices, validation_row_indices)] × (folds · repeats), reproducible from
        ``seed``; every subject is validated exactly once per repeat.
    """
    subjects = np.asarray(dataset.subjects())
    if not 2 <= folds <= subjects.size:
        raise ValueError(f"folds must lie in 2..{subjects.size} (the number of subjects), got {folds}")
    if repeats < 1:
        raise ValueError(f"repeats must be ≥ 1, got {repeats}")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(repeats):
        for group in np.array_split(rng.permutation(subjects), folds):
            is_val = np.isin(dataset.subject, group)
            out.append((np.flatnonzero(~is_val), np.flatnonzero(is_val)))
    return out


def split_tables(
    dataset: Dataset, val: np.ndarray, scaler: Any, rewards_by_level: Mapping[int, Sequence[RewardModel]],
    steady: SteadyStateModel, alpha: float, beta: float,
) -> dict[str, Any]:
    """Tables III–V of one split from fitted parts (validation rows ``val``)."""
    X = scaler.transform(dataset.features[val])
    keys = dataset.condition_keys()[val]
    _, first = np.unique(keys, return_index=True)
    first = np.sort(first)
    Xc = X[first]
    s_phys = dataset.settings[val][first]
    s_ex = dataset.physiological_of_rows()[val][first]
    t4 = table4(steady, Xc.reshape(first.size, -1), normalise(s_phys))
    t3 = {str(S): table3(r, X, dataset.ratings[val]) for S, r in rewards_by_level.items()}
    t5 = {
        str(S): table5(r, steady, Xc, s_phys, s_ex, alpha=alpha, beta=beta)
        for S, r in rewards_by_level.items()
    }
    return {"table3": t3, "table4": t4, "table5": t5}
