"""Inter-rater agreement (``GET /study/interrater``): the batch bootstrap against the
per-resample loop it replaced, side by side in this run, on the study's shape.

Run:  .venv/bin/python bench/bench_interrater.py        (≈ 1 min)

Data: 2 raters × 512 conditions × 4 phases (16 subjects × 32 sets, the paper's study), ratings
1–3 that agree about two times in three, 5 % missing; 1000 resamples (the route's default), per
phase and pooled. The reference computes every resample's statistic on the resampled matrix
with the scalar functions (``bootstrap_ci``), as ``summary`` did before.

Target: the batch bootstrap ≥ 10× faster than the loop, and its intervals equal to 1e-9.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from gaitloop.core import agreement as ag

N_BOOT = 1000
PHASES = 4


def study_ratings(seed: int = 0, n_units: int = 512) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    mats = []
    for _ in range(PHASES):
        first = rng.integers(1, 4, n_units).astype(float)
        second = np.where(rng.random(n_units) < 2 / 3, first, rng.integers(1, 4, n_units))
        m = np.vstack([first, second]).astype(float)
        m[rng.random(m.shape) < 0.05] = np.nan
        mats.append(m)
    return mats


def loop_summary(a: np.ndarray, names: Sequence[str], n_boot: int, seed: int) -> dict[str, Any]:
    """The intervals as computed before: one scalar statistic per resample."""
    def ci(stat: Callable[[np.ndarray], float], offset: int) -> tuple[float, float]:
        return ag.bootstrap_ci(a, stat, n_boot=n_boot, seed=seed + offset)

    return {"exact_ci": ci(ag.exact_agreement, 1),
            "alpha_ci": ci(lambda m: ag.krippendorff_alpha(m, "ordinal"), 2),
            "kappa_ci": ci(lambda m: ag.cohen_weighted_kappa(m[0], m[1]), 10)}


def run(summary: Callable[[np.ndarray, int], dict[str, Any]], mats: list[np.ndarray]) -> tuple[
        float, list[dict[str, Any]]]:
    t = time.perf_counter()
    out = [summary(m, 100 * k) for k, m in enumerate(mats)]
    out.append(summary(np.hstack(mats), 1000))
    return time.perf_counter() - t, out


def main() -> None:
    mats = study_ratings()
    names = ["P01", "P02"]
    t_batch, new = run(lambda m, s: ag.summary(m, names, n_boot=N_BOOT, seed=s), mats)
    t_loop, old = run(lambda m, s: loop_summary(m, names, N_BOOT, s), mats)
    worst = 0.0
    for n, o in zip(new, old, strict=True):
        for key, got in (("exact_ci", n["exact_ci"]), ("alpha_ci", n["alpha_ci"]),
                         ("kappa_ci", n["pairs"][0]["kappa_ci"])):
            worst = max(worst, float(np.max(np.abs(np.subtract(got, o[key])))))
    print(f"inter-rater, {N_BOOT} resamples, 4 phases + pooled, 2 raters × 512 conditions")
    print(f"  loop (before)  {t_loop:7.2f} s")
    print(f"  batch (now)    {t_batch:7.2f} s")
    print(f"  ratio          {t_loop / t_batch:7.1f} ×   (target ≥ 10 ×)")
    print(f"  intervals differ by at most {worst:.1e}   (target ≤ 1e-9)")
    if t_loop / t_batch < 10 or worst > 1e-9:
        raise SystemExit("inter-rater benchmark: target missed")


if __name__ == "__main__":
    main()
