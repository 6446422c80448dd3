"""Re-check the Hyperparameters defaults on a (simulated) study with subject-held-out folds.

For every fold (``core.evaluation.subject_splits``: whole subjects held out) the scaler is fitted
on the training subjects, the reward models once per (S, λ1 = λ2), the steady state once per λ3,
and Tables III and V are evaluated on the held-out subjects for every (α, β) on the same fits.
Reported per configuration (mean over folds):

* Table V overall C1 / C2 (%), and C1 of "no adaptation" (the algorithm stops at the IPG);
* per phase, Table III Δr̄_31 and the held-out concordance (share of validation sample pairs
  with different raw ratings that the reward orders correctly; ties count ½) — scale-free, so S
  and λ can be compared; a phase whose reward spans less than 1e-3 rating units on the held-out
  subjects counts as **collapsed** (its gradient is ~ε: the law cannot use it);
* two references on the same folds, which use no reward model: "no reward" (eq. 6 with α → 0,
  the steady-state residual M x + c − s̃ alone, per λ3) and mean reversion (one step towards the
  training subjects' mean physiological settings, as ``gaitloop evaluate`` reports it). A
  configuration is only evidence for the reward models if it beats both.

``--closed-loop N`` instead runs closed-loop trials (paper strategy only, N unseen virtual
subjects × 10 scenarios, seeded as ``gaitloop simulate trials``) for the candidate defaults in
``CANDIDATES`` and mean reversion, two configurations at a time in spawned processes.

Run:  gaitloop simulate study --subjects 16 --seed 1 --out /tmp/gl_hp16
      .venv/bin/python bench/tune_heldout.py --data /tmp/gl_hp16 [--folds 4 --repeats 2]
      .venv/bin/python bench/tune_heldout.py --data /tmp/gl_hp16 --closed-loop 10 --seed-trials 101
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from gaitloop.core.control import StepContext
from gaitloop.core.dataset import Dataset
from gaitloop.core.evaluation import (
    subject_splits,
    table3,
    table4,
    table5,
    table5_case,
    table5_percentages,
)
from gaitloop.core.model import Hyperparameters, fit_rewards, fit_steady, fitter_for
from gaitloop.core.phases import PHASES
from gaitloop.core.reward import RewardFitError
from gaitloop.core.scaling import Scaler
from gaitloop.core.settings import normalise
from gaitloop.core.strategies import MeanReversionRecommender

LEVELS = (2, 3)
L1_REWARD = (0.1, 0.3, 1.0, 3.0)
L1_STEADY = (1.0, 10.0, 30.0, 100.0)
ALPHA = (0.1, 0.3, 1.0, 3.0)
BETA = (0.01, 0.03, 0.06)
NO_REWARD = 1e-9
"""α for the "no reward" reference: eq. (6) with the reward gradient switched off, i.e. the step
M x + c − s̃ of the steady-state residual alone."""


CANDIDATES: dict[str, dict[str, float] | None] = {
    "S=2 λ=1 λ3=10 α=1 (old default)": {"levels": 2},
    "S=3 λ=1 λ3=10 α=1": {"levels": 3},
    "S=3 λ=3 λ3=10 α=1": {"levels": 3, "l1_quadratic": 3.0, "l1_linear": 3.0},
    "S=3 λ=0.3 λ3=10 α=1": {"levels": 3, "l1_quadratic": 0.3, "l1_linear": 0.3},
    "S=3 λ=1 λ3=10 α=0.3": {"levels": 3, "alpha": 0.3},
    "S=3 λ=1 λ3=10 α=3": {"levels": 3, "alpha": 3.0},
    "S=3 λ=1 λ3=30 α=0.3": {"levels": 3, "l1_steady": 30.0, "alpha": 0.3},
    "S=3 λ=1 λ3=1 α=1": {"levels": 3, "l1_steady": 1.0},
    "S=2 λ=0.3 λ3=10 α=0.3": {"levels": 2, "l1_quadratic": 0.3, "l1_linear": 0.3, "alpha": 0.3},
    "mean reversion": None,
}
"""Closed-loop candidates (Hyperparameters keywords; None: the mean-reversion baseline)."""


def closed_loop(task: tuple[str, str, dict[str, float] | None, int, int]) -> tuple[str, dict[str, Any]]:
    """Trials of one configuration; seeded exactly as ``gaitloop.sim.closed_loop``."""
    from gaitloop.core.model import train_model
    from gaitloop.core.strategies import MeanReversionRecommender, PaperRecommender
    from gaitloop.sim.closed_loop import unseen_draw
    from gaitloop.sim.protocols import SCENARIOS
    from gaitloop.sim.trials import seeded_trial, summarise

    data, name, hyper_kw, n_subjects, seed = task
    ds = load(Path(data))
    if hyper_kw is None:
        mean_settings = np.asarray(ds.settings, dtype=float).mean(axis=0)
        make: Any = lambda: MeanReversionRecommender(mean_settings)
    else:
        model = train_model(ds, Hyperparameters(**hyper_kw), threads=1)
        make = lambda: PaperRecommender(model)
    subjects, profiles = unseen_draw(n_subjects, seed)
    trials = [seeded_trial(s, j, sc, lambda *_: make(), profiles, seed)
              for j, s in enumerate(subjects) for sc in SCENARIOS]
    m = summarise(trials)
    return name, {k: m[k] for k in ("trials", "apt", "improved", "not_degraded", "reached", "ground_truth")}


def run_closed_loop(data: Path, n_subjects: int, seed: int) -> None:
    from multiprocessing import get_context

    tasks = [(str(data), name, kw, n_subjects, seed) for name, kw in CANDIDATES.items()]
    print(f"closed loop: {n_subjects} subjects × 10 scenarios, seed {seed}, paper strategy only")
    with get_context("spawn").Pool(2) as pool:
        for name, res in pool.imap(closed_loop, tasks):
            gt = res["ground_truth"]
            apt = "–" if res["apt"] is None else f"{res['apt']:.1f}"
            print(f"  {name:<34} reached {100 * res['reached']:5.1f} %  APT {apt}"
                  f"  GT {gt['start']:.2f} → {gt['end']:.2f}", flush=True)


def load(directory: Path) -> Dataset:
    from gaitloop.services.tidy import read_tidy, tidy_arrays

    a = tidy_arrays(read_tidy(directory))
    return Dataset(features=a["features"], settings=a["settings"], ratings=a["ratings"],
                   subject=a["subject"], condition=a["condition"], rater=a["rater"],
                   physiological=a["physiological"])


def concordance(r: np.ndarray, ratings: np.ndarray) -> float:
    """Share of pairs with different ratings ordered correctly by r (ties ½); NaN if none."""
    dr = np.sign(r[:, None] - r[None, :])
    dy = np.sign(ratings[:, None] - ratings[None, :])
    mask = dy > 0
    if not mask.any():
        return float("nan")
    return float(((dr[mask] > 0) + 0.5 * (dr[mask] == 0)).mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--folds", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, help="write every configuration's numbers here")
    ap.add_argument("--closed-loop", type=int, default=0, metavar="N",
                    help="run closed-loop trials on N unseen subjects instead of the offline grid")
    ap.add_argument("--seed-trials", type=int, default=101, help="seed of the closed-loop subjects")
    args = ap.parse_args()
    if args.closed_loop:
        run_closed_loop(args.data, args.closed_loop, args.seed_trials)
        return
    ds = load(args.data)
    splits = subject_splits(ds, args.folds, args.seed, args.repeats)
    cap = max(len(t) for t, _ in splits)
    phys = ds.physiological_of_rows()
    keys = ds.condition_keys()
    fitters: dict[int, Any] = {}
    t5: dict[tuple, list[dict]] = {}
    rew: dict[tuple, list[dict]] = {}
    refs: dict[str, list[float]] = {}
    t4: dict[float, list[tuple[float, int]]] = {}
    t0 = time.perf_counter()
    for k, (train, val) in enumerate(splits):
        part = ds.subset(train)
        scaler = Scaler.fit(part.features)
        X = scaler.transform(part.features)
        Xv = scaler.transform(ds.features[val])
        first = np.sort(np.unique(keys[val], return_index=True)[1])
        Xc, s_phys, s_ex = Xv[first], ds.settings[val][first], phys[val][first]
        steadies = {l3: fit_steady(part, X, Hyperparameters(l1_steady=l3)) for l3 in L1_STEADY}
        for l3, st in steadies.items():
            t4.setdefault(l3, []).append((table4(st, Xc.reshape(len(first), -1), normalise(s_phys))["overall"],
                                          int((st.M != 0).sum())))
        ref_rewards = None
        target = phys[train][np.unique(keys[train], return_index=True)[1]].mean(axis=0)
        mr = MeanReversionRecommender(target)
        cases = []
        for i, sp, e in zip(first, s_phys, s_ex, strict=True):
            r = mr.recommend(StepContext(features=ds.features[val][i], settings=sp))
            cases.append(table5_case(r.setting, r.direction, e - sp))
        refs.setdefault("mean reversion", []).append(table5_percentages(cases)["overall"]["C1"])
        for S, lam in itertools.product(LEVELS, L1_REWARD):
            h = Hyperparameters(levels=S, l1_quadratic=lam, l1_linear=lam)
            try:
                rewards = fit_rewards(X, part.ratings, h, fitter_for(fitters, S, 12, cap, h.eps))
            except RewardFitError as exc:
                print(f"fold {k}: S={S} λ={lam}: {exc}")
                continue
            t3 = table3(rewards, Xv, ds.ratings[val])
            per_phase = {}
            for j, (phase, rm) in enumerate(zip(PHASES, rewards, strict=True)):
                r = np.asarray(rm.value(Xv[:, j]))
                per_phase[phase.value] = {
                    "d31": t3[phase.value]["31"],
                    "concordance": concordance(r, ds.ratings[val][:, j]),
                    "collapsed": bool(np.ptp(r) < 1e-3),
                }
            rew.setdefault((S, lam), []).append(per_phase)
            if ref_rewards is None:
                ref_rewards = rewards
                for l3 in L1_STEADY:
                    res = table5(rewards, steadies[l3], Xc, s_phys, s_ex, alpha=NO_REWARD, beta=0.03)
                    refs.setdefault(f"no reward, λ3={l3}", []).append(res["overall"]["C1"])
            for l3, a, b in itertools.product(L1_STEADY, ALPHA, BETA):
                res = table5(rewards, steadies[l3], Xc, s_phys, s_ex, alpha=a, beta=b)
                t5.setdefault((S, lam, l3, a, b), []).append(
                    {"C1": res["overall"]["C1"], "C2": res["overall"]["C2"],
                     "stop_at_ipg": res["no_adaptation"]["C1"],
                     "rows": {row: v["C1"] for row, v in res.items()}}
                )
        print(f"fold {k + 1}/{len(splits)} done ({time.perf_counter() - t0:.0f} s)", flush=True)

    def m(values: list[float]) -> float:
        arr = np.asarray(values, dtype=float)
        return float(np.nanmean(arr)) if np.isfinite(arr).any() else float("nan")

    print(f"\n{len(ds)} rows, {len(ds.subjects())} subjects, {len(splits)} subject-held-out folds"
          f" ({args.folds} folds × {args.repeats} repeats, seed {args.seed})")
    print("\nreward models per (S, λ1 = λ2): held-out concordance / Δr̄_31 per phase, collapsed folds")
    for (S, lam), folds in sorted(rew.items()):
        cells = []
        for p in PHASES:
            c = m([f[p.value]["concordance"] for f in folds])
            d = m([f[p.value]["d31"] for f in folds])
            n_col = sum(f[p.value]["collapsed"] for f in folds)
            cells.append(f"{p.value} {c:.2f}/{d:5.2f}" + (f" ({n_col} coll.)" if n_col else ""))
        print(f"  S={S} λ={lam:<4} " + " | ".join(cells))
    ranked = sorted(t5.items(), key=lambda kv: -m([f["C1"] for f in kv[1]]))
    print("\nTable V overall on held-out subjects, best 15 (S, λ1 = λ2, λ3, α, β): C1, C2, stop at IPG")
    for (S, lam, l3, a, b), folds in ranked[:15]:
        print(f"  S={S} λ={lam:<4} λ3={l3:<5} α={a:<4} β={b:<5} C1 {m([f['C1'] for f in folds]):5.1f}"
              f"  C2 {m([f['C2'] for f in folds]):4.1f}  stop {m([f['stop_at_ipg'] for f in folds]):5.1f}")
    print("\nbest per S and λ (over λ3, α, β):")
    for S, lam in itertools.product(LEVELS, L1_REWARD):
        best = [(cfg, f) for cfg, f in ranked if cfg[0] == S and cfg[1] == lam]
        if best:
            (_, _, l3, a, b), folds = best[0]
            c1 = [f["C1"] for f in folds]
            print(f"  S={S} λ={lam:<4} → λ3={l3:<5} α={a:<4} β={b:<5} C1 {m(c1):5.1f} ± {np.nanstd(c1, ddof=1):4.1f}")
    print("\nTable IV overall ē on held-out subjects (fraction of the range) and non-zeros of M per λ3:")
    for l3, v in t4.items():
        print(f"  λ3={l3:<5} ē = {m([e for e, _ in v]):.4f}, non-zeros {m([k for _, k in v]):.0f} of {7 * 48}")
    print("\nreferences without a reward model (Table V overall C1 on the same folds):")
    for name, v in refs.items():
        print(f"  {name:<22} C1 {m(v):5.1f} ± {np.nanstd(v, ddof=1):4.1f}")
    d = Hyperparameters()
    key = (d.levels, d.l1_quadratic, d.l1_steady, d.alpha, d.beta)
    if key in t5:
        print(f"\ncurrent default {key}: C1 {m([f['C1'] for f in t5[key]]):.1f}")
    if args.json:
        rows = {row for f in next(iter(t5.values())) for row in f["rows"]}
        out = {
            "table5": [{"S": c[0], "lambda": c[1], "l1_steady": c[2], "alpha": c[3], "beta": c[4],
                        "C1": m([f["C1"] for f in v]), "C2": m([f["C2"] for f in v]),
                        "stop_at_ipg": m([f["stop_at_ipg"] for f in v]),
                        "rows": {r: m([f["rows"][r] for f in v]) for r in sorted(rows)}}
                       for c, v in t5.items()],
            "rewards": [{"S": c[0], "lambda": c[1], "phases": {
                p.value: {"concordance": m([f[p.value]["concordance"] for f in v]),
                          "d31": m([f[p.value]["d31"] for f in v]),
                          "collapsed_folds": int(sum(f[p.value]["collapsed"] for f in v))}
                for p in PHASES}} for c, v in rew.items()],
        }
        out["references"] = {k: m(v) for k, v in refs.items()}
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
