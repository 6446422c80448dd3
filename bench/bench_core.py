"""Core benchmarks: every number is measured in this run, ratios side by side.

Run:  .venv/bin/python bench/bench_core.py            (≈ 1 min; cross-validation extrapolated)
      .venv/bin/python bench/bench_core.py --cv 500   (adds the full paper-scale run, ≈ 3 min)
      .venv/bin/python bench/bench_core.py --evaluate 500 [--data DIR] [--workers 2]
          the researcher's command on the real study shape (16 subjects × 32 conditions × 2
          raters; simulated unless --data names a tidy study): per-fit times of the fast path,
          the compiled cvxpy problem and Clarabel called directly, interleaved; retraining
          everything (4 phases + steady state + forward bundle); then `gaitloop evaluate`'s
          function with 500 splits × 4 phases × S ∈ {3, 2} + Tables III–V, new path and the
          previous one (Clarabel, unmerged rows) one after the other, with the load average
          before and after each (≈ 10 min under load)

Targets (N = 512, n = 12, this 2-core machine):
  reward fit S=3 ≤ 0.10 s median and ≤ 1.5 × direct Clarabel on hand-built conic data;
  retrain everything ≤ 0.5 s; 500 splits × 4 phases × {S=3, S=2} ≤ 180 s wall;
  recommendation ≤ 1 ms; feature extraction of 60 s at 200 Hz ≤ 20 ms.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable

import cvxpy as cp
import numpy as np

from gaitloop.core import reward as reward_mod
from gaitloop.core.crossval import cross_validate, default_workers, evaluate_splits
from gaitloop.core.evaluation import make_splits
from gaitloop.core.features import extract_features
from gaitloop.core.model import Hyperparameters, train_model
from gaitloop.core.reward import RewardFitter, map_ratings
from gaitloop.core.reward_conic import build_conic_data, solve_conic
from gaitloop.core.signals import JOINTS, SIDES, Recording, channel_name
from gaitloop.core.synthetic import synthetic_study

L1Q, L1L = 1.0, 1.0


def median_time(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def reward_data(N: int = 512, n: int = 12, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.standard_normal((N, n))
    A = rng.standard_normal((n, n))
    W = -(A @ A.T) / n - 0.1 * np.eye(n)
    r = 0.5 * np.einsum("ij,jk,ik->i", X, W, X) + 0.5 * rng.standard_normal(N)
    return X, np.digitize(r, np.quantile(r, [1 / 3, 2 / 3])) + 1


def straightforward_fit(X: np.ndarray, ratings: np.ndarray, levels: int) -> float:
    """Eq. (5) written the obvious way (no per-sample reward variable, no Parameters)."""
    N, n = X.shape
    W, w, b = cp.Variable((n, n), symmetric=True), cp.Variable(n), cp.Variable()
    quad = cp.hstack([cp.sum(cp.multiply(W, np.outer(x, x))) for x in X])
    cons = [W << -1e-6 * np.eye(n)]
    loss = 0
    for l in range(1, levels):
        y = np.where(map_ratings(ratings, levels) > l + 0.5, 1.0, -1.0)
        xi = cp.Variable(N, nonneg=True)
        cons.append(cp.multiply(y, 0.5 * quad + X @ w + b - l - 0.5) >= 1 - xi)
        loss = loss + cp.sum(xi)
    prob = cp.Problem(cp.Minimize(loss + L1Q * cp.sum(cp.abs(W)) + L1L * cp.norm1(w)), cons)
    prob.solve(solver=cp.CLARABEL)
    return float(prob.value)


def bench_reward(repeat: int) -> dict[str, float]:
    X, r = reward_data()
    out: dict[str, float] = {}
    for S in (3, 2):
        fitter = RewardFitter(12, S, len(X), solver="clarabel")
        fitter.fit(X, r, l1_quadratic=L1Q, l1_linear=L1L)  # compile + first solve
        cvx, direct = [], []
        for _ in range(repeat):  # interleaved so both see the same machine load
            cvx.append(
                median_time(lambda f=fitter: f.fit(X, r, l1_quadratic=L1Q, l1_linear=L1L), 1)
            )
            direct.append(
                median_time(
                    lambda s=S: solve_conic(X, r, levels=s, l1_quadratic=L1Q, l1_linear=L1L), 1
                )
            )
        out[f"reward_S{S}_cvxpy"] = statistics.median(cvx)
        out[f"reward_S{S}_direct"] = statistics.median(direct)
    t = time.perf_counter()
    ref = straightforward_fit(X, r, 3)
    out["reward_S3_straightforward"] = time.perf_counter() - t
    fast = RewardFitter(12, 3, len(X), solver="clarabel").fit(X, r, l1_quadratic=L1Q, l1_linear=L1L)
    out["objective_rel_diff_vs_straightforward"] = abs(fast.objective - ref) / abs(ref)
    # conic data building alone (part of the direct time)
    out["direct_build_only"] = median_time(
        lambda: build_conic_data(X, map_ratings(r, 3), 3, L1Q, L1L, 1e-6), repeat
    )
    return out


def synthetic_recording(seconds: float = 60.0, rate: float = 200.0) -> Recording:
    n = int(seconds * rate)
    t = np.arange(n) / rate
    gi = np.mod(100.0 * t / 1.25, 100.0)
    rng = np.random.default_rng(0)
    chans = {"gait_index": gi}
    for side in SIDES:
        g = gi if side == "right" else np.mod(gi + 50.0, 100.0)
        for joint in JOINTS:
            phase = 2 * np.pi * g / 100.0
            chans[channel_name(joint, "angle", side)] = 0.4 * np.sin(phase) + 0.01 * rng.standard_normal(n)
            chans[channel_name(joint, "torque", side)] = 5 * np.cos(phase) + 0.5 * rng.standard_normal(n)
    return Recording(rate, chans)


def progress_bar(fraction: float, message: str) -> None:
    width = 30
    done = round(width * fraction)
    sys.stderr.write(f"\r  [{'#' * done}{'.' * (width - done)}] {100 * fraction:5.1f}% {message}   ")
    if fraction >= 1.0:
        sys.stderr.write("\n")
    sys.stderr.flush()


def load_avg() -> str:
    try:
        return "/".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


def real_study(data: str | None):  # type: ignore[no-untyped-def]
    """The study as `gaitloop evaluate --data` loads it (simulated 16 × 32 × 2 if no DIR)."""
    import tempfile
    from pathlib import Path

    from gaitloop.cli.sim import _load_dataset

    if data:
        return _load_dataset(Path(data))
    from gaitloop.formats.simulated_study import study_tables
    from gaitloop.formats.tidy import write_tidy
    from gaitloop.sim.study import simulate_study

    out = Path(tempfile.mkdtemp(prefix="bench_core_study_"))
    write_tidy(out, study_tables(simulate_study(16, 0, 2)))
    return _load_dataset(out)


def bench_fits_real(ds, repeat: int) -> None:  # type: ignore[no-untyped-def]
    """Per fit on one split's training rows: fast path (merged rows, interior-point method),
    the compiled cvxpy problem (Clarabel, unmerged) and Clarabel on hand-built data, interleaved."""
    from gaitloop.core.fitting import merge_rows
    from gaitloop.core.scaling import Scaler

    train, _ = make_splits(ds, 1, seed=0)[0]
    part = ds.subset(train)
    X = Scaler.fit(part.features).transform(part.features)
    h = Hyperparameters()
    lq, ll = h.l1_quadratic, h.l1_linear
    print(f"\nreward fit on a training split of the real shape: N = {len(train)} rows, n = 12, "
          f"λ1 = {lq}, λ2 = {ll}; medians over 4 phases × {repeat} interleaved runs")
    for S in (3, 2):
        fast = RewardFitter(12, S, len(train), solver="ipm")
        old = RewardFitter(12, S, len(train), solver="clarabel")
        old.fit(X[:, 0], part.ratings[:, 0], l1_quadratic=lq, l1_linear=ll)  # compile
        t_new, t_old, t_dir, worst, rows = [], [], [], 0.0, []
        for _ in range(repeat):
            for j in range(4):
                x, r = X[:, j], part.ratings[:, j]
                t = time.perf_counter()
                xm, rm, cm = merge_rows(x, r, S)
                a = fast.fit(xm, rm, l1_quadratic=lq, l1_linear=ll, weights=cm)
                t_new.append(time.perf_counter() - t)
                t = time.perf_counter()
                old.fit(x, r, l1_quadratic=lq, l1_linear=ll)
                t_old.append(time.perf_counter() - t)
                t = time.perf_counter()
                d = solve_conic(x, r, levels=S, l1_quadratic=lq, l1_linear=ll)
                t_dir.append(time.perf_counter() - t)
                worst = max(worst, (a.objective - d.objective) / abs(d.objective))
                rows.append(len(xm))
        n, o, d = (statistics.median(v) for v in (t_new, t_old, t_dir))
        print(f"  S={S}: fast {n * 1e3:6.1f} ms ({int(np.median(rows))} merged rows) | compiled "
              f"cvxpy {o * 1e3:6.1f} ms | direct Clarabel {d * 1e3:6.1f} ms | fast/direct "
              f"{n / d:4.2f}, cvxpy/direct {o / d:4.2f} | objective fast − direct ≤ "
              f"{worst:+.1e} (relative) | fallbacks {fast.fallbacks} | load {load_avg()}")


def bench_retrain(ds, repeat: int) -> None:  # type: ignore[no-untyped-def]
    """train_model + train_forward on all rows, fast path then Clarabel fits (each first run
    not counted: it compiles; the training job's process keeps train_model's compiled problems,
    train_forward compiles its own on every call, as in the job)."""
    from gaitloop.core.forward import train_forward

    times: dict[str, list[float]] = {"ipm": [], "clarabel": []}
    parts: dict[str, list[tuple[float, float]]] = {"ipm": [], "clarabel": []}
    for solver, runs in times.items():
        reward_mod.DEFAULT_SOLVER = solver
        try:
            for k in range(repeat + 1):
                t = time.perf_counter()
                m = train_model(ds)
                t1 = time.perf_counter()
                train_forward(ds, m)
                t2 = time.perf_counter()
                if k:
                    runs.append(t2 - t)
                    parts[solver].append((t1 - t, t2 - t1))
        finally:
            reward_mod.DEFAULT_SOLVER = "ipm"
    print(f"\nretrain everything (4 phases + steady state + forward bundle of 8 members), "
          f"N = {len(ds)}, median of {repeat} (load {load_avg()}):")
    for solver, label in (("ipm", "fast path"), ("clarabel", "Clarabel fits")):
        med = statistics.median(times[solver])
        a = statistics.median(p[0] for p in parts[solver])
        b = statistics.median(p[1] for p in parts[solver])
        print(f"  {label:13s} {med:.2f} s (train_model {a:.2f} s + train_forward {b:.2f} s)"
              + (" (target ≤ 2 s)" if solver == "ipm" else ""))
    print(f"  ratio {statistics.median(times['clarabel']) / statistics.median(times['ipm']):.2f}")


def bench_evaluate(ds, splits: int, workers: int, old_splits: int) -> None:  # type: ignore[no-untyped-def]
    """`gaitloop evaluate`'s function, new path then the previous one, same splits."""
    from gaitloop.sim.evaluation import evaluate_study

    print(f"\ngaitloop evaluate: {len(ds)} rows, {np.unique(ds.condition_keys()).size} conditions, "
          f"{workers} workers, 4 phases × S ∈ {{3, 2}} + Tables III–V + mean reversion")
    walls = {}
    c1 = {}
    for label, solver, merge, k in (("new", "ipm", True, splits),
                                    ("old", "clarabel", False, old_splits)):
        before = load_avg()
        t = time.perf_counter()
        out = evaluate_study(ds, splits=k, seed=0, workers=workers, progress=progress_bar,
                             solver=solver, merge=merge)
        wall = time.perf_counter() - t
        walls[label] = wall * splits / k
        c1[label] = out["table5"]["S2"]["overall"]["c1"]
        print(f"  {label} ({solver}{', merged rows' if merge else ''}): {k} splits in {wall:.1f} s"
              + (f" (→ {splits} splits ≈ {walls[label]:.0f} s)" if k != splits else "")
              + f" | load before {before}, after {load_avg()}"
              + (" | target ≤ 60 s" if label == "new" else ""))
    print(f"  ratio old/new {walls['old'] / walls['new']:.2f}; Table V overall C1 (S=2): "
          f"new {c1['new'][0]:.2f} ± {c1['new'][1]:.2f} %, old {c1['old'][0]:.2f} ± {c1['old'][1]:.2f} %")


def main_evaluate(args: argparse.Namespace) -> None:
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"Python {platform.python_version()}, numpy {np.__version__}, cvxpy {cp.__version__}")
    print(f"load average at start: {load_avg()}")
    ds = real_study(args.data)
    bench_fits_real(ds, max(1, args.repeat // 2))
    bench_retrain(ds, 3)
    bench_evaluate(ds, args.evaluate, args.workers, args.old_splits or args.evaluate)
    print(f"load average at end: {load_avg()}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=7, help="repetitions per timing (median)")
    ap.add_argument("--cv", type=int, default=20, help="cross-validation splits to run (500 = paper)")
    ap.add_argument("--evaluate", type=int, default=0,
                    help="splits of the real-shape `gaitloop evaluate` benchmark (500 = paper); "
                         "runs that benchmark instead of the others")
    ap.add_argument("--old-splits", type=int, default=0,
                    help="splits of the previous path's run (default: the same; fewer are "
                         "extrapolated)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes for --evaluate")
    ap.add_argument("--data", default=None, help="tidy study for --evaluate (default: simulate)")
    args = ap.parse_args()
    if args.evaluate:
        main_evaluate(args)
        return

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"Python {platform.python_version()}, numpy {np.__version__}, cvxpy {cp.__version__}")
    try:
        print(f"load average before: {os.getloadavg()}")
    except OSError:
        pass

    res = bench_reward(args.repeat)
    print("\nreward fit, N = 512, n = 12 (median of", args.repeat, "interleaved runs)")
    for S in (3, 2):
        a, b = res[f"reward_S{S}_cvxpy"], res[f"reward_S{S}_direct"]
        print(f"  S={S}: compiled cvxpy {a * 1e3:7.1f} ms | direct Clarabel {b * 1e3:7.1f} ms"
              f" | ratio {a / b:4.2f} (target ≤ 1.5)" + (" | target ≤ 100 ms" if S == 3 else ""))
    print(f"  straightforward cvxpy model, S=3, one run: {res['reward_S3_straightforward']:.2f} s"
          f" = {res['reward_S3_straightforward'] / res['reward_S3_cvxpy']:.0f} × compact;"
          f" objectives agree to {res['objective_rel_diff_vs_straightforward']:.1e} (relative)")
    print(f"  (building the conic data by hand: {res['direct_build_only'] * 1e3:.1f} ms of the direct time)")

    study = synthetic_study(n_subjects=16, seed=0)  # 512 rows
    print()
    for S in (2, 3):
        hyper = Hyperparameters(levels=S)
        for threads in (1, 2):
            train_model(study, hyper, threads=threads)  # compile once (process-wide cache)
            t_train = median_time(
                lambda h=hyper, k=threads: train_model(study, h, threads=k), max(3, args.repeat // 2)
            )
            print(f"retrain everything (4 reward models + steady state), S={S}, N=512,"
                  f" {threads} thread(s): {t_train:.3f} s (target ≤ 0.5 s)")
    model = train_model(study, Hyperparameters())
    x, s = study.features[7], study.settings[7]
    t_rec = median_time(lambda: [model.recommend(x, s) for _ in range(100)], args.repeat) / 100
    print(f"recommendation from raw features: {t_rec * 1e3:.3f} ms (target ≤ 1 ms)")
    rec = synthetic_recording()
    t_feat = median_time(lambda: extract_features(rec), args.repeat)
    print(f"feature extraction, 60 s at 200 Hz: {t_feat * 1e3:.2f} ms (target ≤ 20 ms)")

    # CPU cost of one split, in this process (independent of other users of the machine)
    splits = make_splits(study, 4, seed=99)
    fitters: dict[int, RewardFitter] = {}
    evaluate_splits(study, splits[:1], Hyperparameters(), (3, 2), fitters)  # compile
    c0, w0 = time.process_time(), time.perf_counter()
    evaluate_splits(study, splits[1:], Hyperparameters(), (3, 2), fitters)
    cpu_split, wall_split = (time.process_time() - c0) / 3, (time.perf_counter() - w0) / 3
    print(f"\none split (scaler + steady state + 4 phases × S∈{{3,2}} + Tables III–V), in-process:"
          f" {cpu_split:.3f} s CPU, {wall_split:.3f} s wall"
          f" → 500 splits on 2 free cores ≈ {500 * cpu_split / 2:.0f} s")

    workers = default_workers()
    print(f"\ncross-validation: {args.cv} splits × 4 phases × S∈{{3,2}} on {workers} worker processes"
          f" (load average now: {os.getloadavg()[0]:.2f})")
    t = time.perf_counter()
    cv = cross_validate(study, splits=args.cv, seed=0, workers=workers, progress=progress_bar)
    wall = time.perf_counter() - t
    per_split = wall / args.cv
    print(f"  wall {wall:.1f} s = {per_split:.3f} s/split (incl. worker start-up)"
          + (f"; extrapolated to 500 splits: {500 * per_split:.0f} s" if args.cv < 500 else "")
          + " (target ≤ 180 s)")
    c1 = cv["table5"]["2"]["overall"]["C1"]
    print(f"  sanity: Table V overall C1 (S=2) = {c1['mean']:.1f} ± {c1['sd']:.1f} %")
    try:
        print(f"load average after: {os.getloadavg()}")
    except OSError:
        pass


if __name__ == "__main__":
    main()
