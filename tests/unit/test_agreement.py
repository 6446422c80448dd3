"""Inter-rater statistics (gaitloop.core.agreement) against hand-checked cases and a published
worked example."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaitloop.core.agreement import (
    LEVELS,
    alpha_resampled,
    bootstrap_ci,
    cohen_weighted_kappa,
    exact_agreement,
    exact_agreement_resampled,
    kappa_resampled,
    krippendorff_alpha,
    resample_indices,
    summary,
)

NA = np.nan
# Krippendorff, K. (2011). Computing Krippendorff's Alpha-Reliability. Annenberg School for
# Communication, Departmental Papers (ASC) 43, section C: 4 observers × 12 units, values 1–5,
# with missing data. Published results: nominal 0.743, ordinal 0.815, interval 0.849,
# ratio 0.797.
KRIPPENDORFF_2011 = [
    [1, 2, 3, 3, 2, 1, 4, 1, 2, NA, NA, NA],
    [1, 2, 3, 3, 2, 2, 4, 1, 2, 5, NA, 3],
    [NA, 3, 3, 3, 2, 3, 4, 2, 2, 5, 1, NA],
    [1, 2, 3, 3, 2, 4, 4, 1, 2, 5, 1, NA],
]


@pytest.mark.parametrize(("level", "published"), [
    ("nominal", 0.743), ("ordinal", 0.815), ("interval", 0.849), ("ratio", 0.797)])
def test_alpha_reproduces_krippendorff_2011(level: str, published: float) -> None:
    assert round(krippendorff_alpha(KRIPPENDORFF_2011, level), 3) == published


def test_alpha_hand_checked_two_raters() -> None:
    # units (1,1), (2,2), (1,2): coincidences o11=2, o22=2, o12=o21=1; n1=n2=3, n=6.
    # nominal: D_o = 2/6, D_e = 2·3·3/(6·5) = 0.6 → α = 1 − (1/3)/0.6 = 4/9.
    d = [[1, 2, 1], [1, 2, 2]]
    assert krippendorff_alpha(d, "nominal") == pytest.approx(4 / 9)
    # ordinal with two values equals nominal up to the constant δ² = (3/2 + 3/2)²… same ratio
    assert krippendorff_alpha(d, "ordinal") == pytest.approx(4 / 9)
    # perfect agreement → 1; a unit with one value is not pairable and is ignored
    assert krippendorff_alpha([[1, 2, 3, 3], [1, 2, 3, NA]]) == pytest.approx(1.0)
    # no variation at all: undefined, not an error
    assert math.isnan(krippendorff_alpha([[2, 2], [2, 2]]))


def test_weighted_kappa_hand_checked() -> None:
    # 4 units: (1,1) (2,2) (3,3) (1,3). Marginals A: 1:.5, 2:.25, 3:.25; B: 1:.25 2:.25 3:.5.
    a, b = [1, 2, 3, 1], [1, 2, 3, 3]
    # linear weights: observed disagreement = 1/4 · 1 = .25;
    # expected = Σ pA_i pB_j |i−j|/2 = (.5·.25·.5 + .5·.5·1 + .25·.25·.5 + .25·.5·.5
    #           + .25·.25·1 + .25·.25·.5) = .0625+.25+.03125+.0625+.0625+.03125 = .5
    assert cohen_weighted_kappa(a, b, weights="linear") == pytest.approx(1 - 0.25 / 0.5)
    # unweighted: p_o = .75, p_e = .5·.25 + .25·.25 + .25·.5 = .3125 → κ = .4375/.6875
    assert cohen_weighted_kappa(a, b, weights="none") == pytest.approx(0.4375 / 0.6875)
    assert cohen_weighted_kappa([1, 2, 3], [1, 2, 3]) == pytest.approx(1.0)
    # missing values are skipped pairwise
    assert cohen_weighted_kappa([1, 2, NA, 3, 1], [1, 2, 2, 3, 3]) == pytest.approx(0.5)


def test_weighted_kappa_matches_scikit_learn() -> None:
    sk = pytest.importorskip("sklearn.metrics")
    rng = np.random.default_rng(3)
    a = rng.integers(1, 4, 60)
    b = np.clip(a + rng.integers(-1, 2, 60), 1, 3)
    for ours, theirs in (("linear", "linear"), ("quadratic", "quadratic"), ("none", None)):
        assert cohen_weighted_kappa(a, b, weights=ours) == pytest.approx(
            sk.cohen_kappa_score(a, b, weights=theirs))


def test_exact_agreement_pairs() -> None:
    assert exact_agreement([[1, 2, 3, 3], [1, 2, 2, 3]]) == pytest.approx(0.75)
    # three raters, one unit: pairs (1,1) agree, (1,2) (1,2) do not → 1/3
    assert exact_agreement([[1], [1], [2]]) == pytest.approx(1 / 3)


def test_bootstrap_ci_brackets_the_estimate_and_is_seeded() -> None:
    rng = np.random.default_rng(0)
    truth = rng.integers(1, 4, 80).astype(float)
    noisy = np.clip(truth + (rng.random(80) < 0.2) * rng.choice([-1, 1], 80), 1, 3)
    d = np.vstack([truth, noisy])
    est = krippendorff_alpha(d)
    lo, hi = bootstrap_ci(d, krippendorff_alpha, n_boot=200, seed=1)
    assert lo < est < hi
    assert (lo, hi) == bootstrap_ci(d, krippendorff_alpha, n_boot=200, seed=1)
    s = summary(d, ["A", "B"], n_boot=100)
    assert s["n_units"] == 80 and len(s["pairs"]) == 1
    assert s["alpha_ci"][0] < s["alpha"] < s["alpha_ci"][1]


@pytest.mark.parametrize("n_raters,n_units,seed", [(2, 40, 0), (3, 25, 1), (4, 12, 2), (2, 3, 3)])
def test_resampled_statistics_equal_the_statistic_of_each_resample(
        n_raters: int, n_units: int, seed: int) -> None:
    """The batch statistics behind summary's intervals give, resample by resample, what the
    scalar statistics give on the resampled matrix (with missing ratings and absent values)."""
    rng = np.random.default_rng(seed)
    a = rng.integers(1, 4, (n_raters, n_units)).astype(float)
    a[rng.random(a.shape) < 0.25] = np.nan
    n_boot = 60
    idx = resample_indices(n_units, n_boot, seed)
    draws = np.random.default_rng(seed)  # the draws bootstrap_ci makes with this seed
    resamples = [a[:, draws.integers(0, n_units, n_units)] for _ in range(n_boot)]
    batches = {level: alpha_resampled(a, idx, level) for level in LEVELS}
    exact = exact_agreement_resampled(a, idx)
    kappa = kappa_resampled(a[0], a[1], idx)
    for b, m in enumerate(resamples):
        for level in LEVELS:
            np.testing.assert_allclose(batches[level][b], krippendorff_alpha(m, level),
                                       atol=1e-12)
        np.testing.assert_allclose(exact[b], exact_agreement(m), atol=1e-12)
        np.testing.assert_allclose(kappa[b], cohen_weighted_kappa(m[0], m[1]), atol=1e-12)


def test_summary_intervals_are_the_bootstrap_intervals() -> None:
    rng = np.random.default_rng(7)
    a = rng.integers(1, 4, (3, 30)).astype(float)
    a[rng.random(a.shape) < 0.2] = np.nan
    out = summary(a, ["A", "B", "C"], n_boot=200, seed=4)
    np.testing.assert_allclose(out["alpha_ci"], bootstrap_ci(
        a, lambda m: krippendorff_alpha(m, "ordinal"), n_boot=200, seed=6), atol=1e-12)
    np.testing.assert_allclose(out["exact_ci"], bootstrap_ci(a, exact_agreement, n_boot=200,
                                                             seed=5), atol=1e-12)
    np.testing.assert_allclose(out["pairs"][0]["kappa_ci"], bootstrap_ci(
        a, lambda m: cohen_weighted_kappa(m[0], m[1]), n_boot=200, seed=14), atol=1e-12)
