"""Inter-rater agreement statistics for ordinal ratings (pure numpy).

Used for the therapists' per-phase ratings 1–3 of a condition (paper §IV-B) when several
therapists rated the same condition. All functions take ratings as floats with ``nan`` for
"this rater did not rate this unit".

* :func:`exact_agreement` — share of rater pairs (over units rated by both) that gave the same
  value; with two raters simply the share of units with equal ratings.
* :func:`cohen_weighted_kappa` — Cohen (1968) weighted kappa of two raters over the units both
  rated, κ_w = 1 − Σ w_ij o_ij / Σ w_ij e_ij with disagreement weights w_ij = |i − j|/(K − 1)
  (``"linear"``) or (|i − j|/(K − 1))² (``"quadratic"``), o the observed and e the
  chance-expected (product of the marginals) proportions over the categories.
* :func:`krippendorff_alpha` — Krippendorff's α for any number of raters with missing values,
  computed from the coincidence matrix (Krippendorff 2011, "Computing Krippendorff's
  Alpha-Reliability", Annenberg School for Communication, Departmental Papers 43): α = 1 − D_o/D_e
  with the nominal, ordinal, interval or ratio difference function. Units with fewer than two
  values are not pairable and are dropped, as in the paper.
* :func:`bootstrap_ci` — percentile confidence interval of any of these statistics by resampling
  *units* (conditions) with replacement, seeded. (Krippendorff's own bootstrap resamples
  coincidences; resampling units is the common, more conservative choice for clustered designs
  and is what we document.)

A statistic that is undefined for the data (no pairable unit, or no variation at all so that the
expected disagreement is zero) is ``nan``, never an exception.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = [
    "LEVELS",
    "alpha_resampled",
    "bootstrap_ci",
    "cohen_weighted_kappa",
    "exact_agreement",
    "exact_agreement_resampled",
    "kappa_resampled",
    "krippendorff_alpha",
    "pairwise_kappas",
    "resample_indices",
    "summary",
]

LEVELS = ("nominal", "ordinal", "interval", "ratio")


def _matrix(data: Any) -> np.ndarray:
    """raters × units as float with nan for missing."""
    a = np.array(data, dtype=float)
    if a.ndim != 2:
        raise ValueError(f"ratings must be a raters × units matrix, got shape {a.shape}")
    return a


def exact_agreement(data: Any) -> float:
    """Share of agreeing rater pairs over all (unit, pair) with both values present."""
    a = _matrix(data)
    agree = total = 0
    for i in range(a.shape[0]):
        for j in range(i + 1, a.shape[0]):
            both = ~np.isnan(a[i]) & ~np.isnan(a[j])
            total += int(both.sum())
            agree += int((a[i][both] == a[j][both]).sum())
    return agree / total if total else float("nan")


def cohen_weighted_kappa(
    a: Sequence[float], b: Sequence[float], categories: Sequence[float] = (1, 2, 3),
    weights: str = "linear",
) -> float:
    """Weighted kappa of two raters over the units both rated (see module docstring).

    ``weights``: "linear", "quadratic" or "none" (unweighted Cohen's kappa).
    """
    x = np.asarray(a, dtype=float)
    y = np.asarray(b, dtype=float)
    if x.shape != y.shape:
        raise ValueError("both raters need one value per unit")
    both = ~np.isnan(x) & ~np.isnan(y)
    x, y = x[both], y[both]
    if x.size == 0:
        return float("nan")
    cats = np.asarray(categories, dtype=float)
    k = cats.size
    order = np.argsort(cats)
    xi = order[np.clip(np.searchsorted(cats[order], x), 0, k - 1)]
    yi = order[np.clip(np.searchsorted(cats[order], y), 0, k - 1)]
    bad = (cats[xi] != x) | (cats[yi] != y)
    if bad.any():
        v = x[cats[xi] != x][0] if (cats[xi] != x).any() else y[cats[yi] != y][0]
        raise ValueError(f"rating {v} is not one of the categories {list(cats)}")
    obs = np.zeros((k, k))
    np.add.at(obs, (xi, yi), 1.0)
    obs /= obs.sum()
    exp = np.outer(obs.sum(axis=1), obs.sum(axis=0))
    d = np.abs(np.subtract.outer(np.arange(k), np.arange(k))) / max(k - 1, 1)
    if weights == "linear":
        w = d
    elif weights == "quadratic":
        w = d**2
    elif weights == "none":
        w = (d > 0).astype(float)
    else:
        raise ValueError("weights must be 'linear', 'quadratic' or 'none'")
    de = float((w * exp).sum())
    if de == 0.0:
        return float("nan")
    return 1.0 - float((w * obs).sum()) / de


def _delta2(values: np.ndarray, n_c: np.ndarray, level: str) -> np.ndarray:
    """Squared difference δ²_ck between the distinct values (Krippendorff 2011, §E)."""
    v = values
    if level == "nominal":
        return (np.subtract.outer(v, v) != 0).astype(float)
    if level == "interval":
        return np.subtract.outer(v, v) ** 2
    if level == "ratio":
        s = np.add.outer(v, v)
        with np.errstate(invalid="ignore", divide="ignore"):
            r = (np.subtract.outer(v, v) / s) ** 2
        return np.nan_to_num(r)
    if level == "ordinal":
        # δ_cg = Σ_{h=c}^{g} n_h − (n_c + n_g)/2 for c ≤ g (symmetric)
        cum = np.cumsum(n_c)
        idx = np.arange(v.size)
        lo, hi = np.minimum.outer(idx, idx), np.maximum.outer(idx, idx)
        return (cum[hi] - (cum[lo] - n_c[lo]) - (n_c[lo] + n_c[hi]) / 2.0) ** 2
    raise ValueError(f"level must be one of {LEVELS}")


def krippendorff_alpha(data: Any, level: str = "ordinal") -> float:
    """Krippendorff's α of a raters × units matrix (nan = missing); see the module docstring."""
    a = _matrix(data)
    values = np.unique(a[~np.isnan(a)])
    if values.size == 0:
        return float("nan")
    # counts[u, c]: how many raters gave value c to unit u; only units with ≥ 2 values pair
    counts = (a.T[:, :, None] == values[None, None, :]).sum(axis=1).astype(float)
    m = counts.sum(axis=1)
    keep = m >= 2
    counts, m = counts[keep], m[keep]
    # o_ck = Σ_u (n_uc n_uk − [c = k] n_uc) / (m_u − 1)
    weighted = counts / (m - 1)[:, None]
    coinc = weighted.T @ counts - np.diag(weighted.sum(axis=0))
    n_c = coinc.sum(axis=1)
    n = n_c.sum()
    if n <= 1:
        return float("nan")
    d2 = _delta2(values, n_c, level)
    d_o = float((coinc * d2).sum()) / n
    d_e = float((np.outer(n_c, n_c) * d2).sum()) / (n * (n - 1))
    if d_e == 0.0:
        return float("nan")
    return 1.0 - d_o / d_e


def bootstrap_ci(
    data: Any, statistic: Callable[[np.ndarray], float], *, n_boot: int = 1000,
    confidence: float = 0.95, seed: int = 0,
) -> tuple[float, float]:
    """Percentile CI of ``statistic(raters × units)`` over bootstrap resamples of the units.

    Resamples on which the statistic is undefined (nan) are left out; if fewer than half are
    defined, the interval is (nan, nan).
    """
    a = _matrix(data)
    n_units = a.shape[1]
    if n_units < 2 or n_boot < 1:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    stats = np.empty(n_boot)
    for b in range(n_boot):
        stats[b] = statistic(a[:, rng.integers(0, n_units, n_units)])
    return _percentiles(stats, n_boot, confidence)


def pairwise_kappas(
    data: Any, names: Sequence[str], weights: str = "linear",
    categories: Sequence[float] = (1, 2, 3),
) -> list[dict[str, Any]]:
    """Weighted kappa (and exact agreement, unit count) for every pair of raters."""
    a = _matrix(data)
    out = []
    for i in range(a.shape[0]):
        for j in range(i + 1, a.shape[0]):
            both = ~np.isnan(a[i]) & ~np.isnan(a[j])
            out.append({
                "raters": [names[i], names[j]],
                "n_units": int(both.sum()),
                "exact": exact_agreement(a[[i, j]]),
                "kappa": cohen_weighted_kappa(a[i], a[j], categories, weights),
            })
    return out


def _clean(v: float) -> float | None:
    return None if v is None or not np.isfinite(v) else float(v)


def resample_indices(n_units: int, n_boot: int, seed: int) -> np.ndarray:
    """The units drawn in each of ``n_boot`` bootstrap resamples of ``n_units`` units, shape
    (n_boot, n_units): the draws :func:`bootstrap_ci` makes with the same seed."""
    return np.random.default_rng(seed).integers(0, n_units, (n_boot, n_units))


def _histograms(keys: np.ndarray, idx: np.ndarray, n_keys: int) -> np.ndarray:
    """How often each key (0 … n_keys − 1, one per unit) occurs in each resample, shape
    (n_boot, n_keys)."""
    n_boot = idx.shape[0]
    flat = (keys[idx] + n_keys * np.arange(n_boot)[:, None]).ravel()
    return np.bincount(flat, minlength=n_boot * n_keys).reshape(n_boot, n_keys).astype(float)


def _percentiles(stats: np.ndarray, n_boot: int, confidence: float) -> tuple[float, float]:
    stats = stats[~np.isnan(stats)]
    if stats.size < n_boot / 2:
        return float("nan"), float("nan")
    lo, hi = np.quantile(stats, [(1 - confidence) / 2, (1 + confidence) / 2])
    return float(lo), float(hi)


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def exact_agreement_resampled(a: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """:func:`exact_agreement` of every resample at once; ``idx`` from
    :func:`resample_indices`, shape (n_boot, units) → (n_boot,)."""
    agree = np.zeros(a.shape[1])
    total = np.zeros(a.shape[1])
    for i in range(a.shape[0]):
        for j in range(i + 1, a.shape[0]):
            both = ~np.isnan(a[i]) & ~np.isnan(a[j])
            total += both
            agree += both & (a[i] == a[j])
    return _ratio(agree[idx].sum(axis=1), total[idx].sum(axis=1))


def _kappa_weights(k: int, weights: str) -> np.ndarray:
    d = np.abs(np.subtract.outer(np.arange(k), np.arange(k))) / max(k - 1, 1)
    if weights == "linear":
        return d
    if weights == "quadratic":
        return d**2
    if weights == "none":
        return (d > 0).astype(float)
    raise ValueError("weights must be 'linear', 'quadratic' or 'none'")


def kappa_resampled(x: np.ndarray, y: np.ndarray, idx: np.ndarray,
                    categories: Sequence[float] = (1, 2, 3),
                    weights: str = "linear") -> np.ndarray:
    """:func:`cohen_weighted_kappa` of two raters' rows in every resample at once, (n_boot,).
    Values outside ``categories`` are refused by :func:`cohen_weighted_kappa` on the data."""
    cats = np.sort(np.asarray(categories, dtype=float))
    k = cats.size
    both = ~np.isnan(x) & ~np.isnan(y)
    xi = np.clip(np.searchsorted(cats, np.nan_to_num(x)), 0, k - 1)
    yi = np.clip(np.searchsorted(cats, np.nan_to_num(y)), 0, k - 1)
    cell = np.where(both, xi * k + yi, k * k)  # the last key: not rated by both
    obs = _histograms(cell, idx, k * k + 1)[:, :-1].reshape(-1, k, k)
    n = obs.sum(axis=(1, 2))
    obs = obs / np.where(n > 0, n, 1.0)[:, None, None]
    exp = obs.sum(axis=2)[:, :, None] * obs.sum(axis=1)[:, None, :]
    w = _kappa_weights(k, weights)
    de = (w * exp).sum(axis=(1, 2))
    kappa = 1.0 - _ratio((w * obs).sum(axis=(1, 2)), de)
    return np.where(n > 0, kappa, np.nan)


def alpha_resampled(a: np.ndarray, idx: np.ndarray, level: str = "ordinal") -> np.ndarray:
    """:func:`krippendorff_alpha` of every resample at once, (n_boot,). A unit's share of the
    coincidence matrix depends only on how many raters gave it each value, so a resample's
    matrix is the sum of its units' shares, counted by kind of unit; a value that no unit of a
    resample has adds nothing."""
    values = np.unique(a[~np.isnan(a)])
    if values.size == 0:
        return np.full(idx.shape[0], np.nan)
    per_unit = (a.T[:, :, None] == values[None, None, :]).sum(axis=1)  # (units, V)
    kinds, kind_of = np.unique(per_unit, axis=0, return_inverse=True)
    kinds = kinds.astype(float)
    m = kinds.sum(axis=1)
    share = np.zeros((len(kinds), values.size, values.size))
    pairable = m >= 2
    pk, mk = kinds[pairable], m[pairable]
    share[pairable] = (pk[:, :, None] * pk[:, None, :]
                       - pk[:, :, None] * np.eye(values.size)) / (mk - 1)[:, None, None]
    counts = _histograms(kind_of.ravel(), idx, len(kinds))
    coinc = (counts @ share.reshape(len(kinds), -1)).reshape(-1, values.size, values.size)
    n_c = coinc.sum(axis=2)
    n = n_c.sum(axis=1)
    if level == "ordinal":
        cum = np.cumsum(n_c, axis=1)
        ix = np.arange(values.size)
        lo, hi = np.minimum.outer(ix, ix), np.maximum.outer(ix, ix)
        d2 = (cum[:, hi] - (cum[:, lo] - n_c[:, lo]) - (n_c[:, lo] + n_c[:, hi]) / 2.0) ** 2
    else:
        d2 = np.broadcast_to(_delta2(values, n_c[0], level), coinc.shape)
    d_o = _ratio((coinc * d2).sum(axis=(1, 2)), n)
    d_e = _ratio((n_c[:, :, None] * n_c[:, None, :] * d2).sum(axis=(1, 2)), n * (n - 1))
    alpha = 1.0 - _ratio(d_o, d_e)
    return np.where((n > 1) & (d_e > 0), alpha, np.nan)


def summary(
    data: Any, names: Sequence[str], *, n_boot: int = 1000, seed: int = 0,
    weights: str = "linear", confidence: float = 0.95, categories: Sequence[float] = (1, 2, 3),
) -> dict[str, Any]:
    """Exact agreement, pairwise weighted kappas and ordinal α, each with a bootstrap CI.

    The intervals are those of :func:`bootstrap_ci` (same resamples for the same seeds), with
    every resample's statistic computed at once. Returns JSON-ready numbers (None where
    undefined).
    """
    a = _matrix(data)
    pairable = int((np.sum(~np.isnan(a), axis=0) >= 2).sum())
    n_units = a.shape[1]

    def ci(stat: Callable[[np.ndarray], np.ndarray], offset: int) -> list[float | None]:
        if n_units < 2 or n_boot < 1:
            return [None, None]
        lo, hi = _percentiles(stat(resample_indices(n_units, n_boot, seed + offset)), n_boot,
                              confidence)
        return [_clean(lo), _clean(hi)]

    pairs = []
    for p_i, p in enumerate(pairwise_kappas(a, names, weights, categories)):
        i, j = names.index(p["raters"][0]), names.index(p["raters"][1])

        def kappa(c: np.ndarray, i: int = i, j: int = j) -> np.ndarray:
            return kappa_resampled(a[i], a[j], c, categories, weights)

        p["kappa_ci"] = ci(kappa, 10 + p_i)
        p["exact"] = _clean(p["exact"])
        p["kappa"] = _clean(p["kappa"])
        pairs.append(p)
    return {
        "n_units": pairable,
        "n_raters": int(a.shape[0]),
        "exact": _clean(exact_agreement(a)),
        "exact_ci": ci(lambda c: exact_agreement_resampled(a, c), 1),
        "alpha": _clean(krippendorff_alpha(a, "ordinal")),
        "alpha_ci": ci(lambda c: alpha_resampled(a, c, "ordinal"), 2),
        "pairs": pairs,
        "weights": weights,
        "confidence": confidence,
        "n_boot": n_boot,
    }
