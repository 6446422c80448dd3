"""Issue 9, round 8 (docs/recommender-round-8.md): the ceiling of "not degraded" and the IPG
estimate's error. A research script, not a benchmark (``make bench`` runs ``bench_*.py`` only).

    python bench/round8.py ceiling SEED            oracle variants on the test draw of SEED
    python bench/round8.py noise SEED SIGMA...     oracle_jump aiming at IPG + N(0, σ²) grid steps
    python bench/round8.py esterr DATA FOLD        forward's estimate error on a development fold
    python bench/round8.py offline DATA SPEC...    cross-fitted error of IPG estimator variants
    python bench/round8.py waveform DATA           the same, with cycle-binned torque/power curves
    python bench/round8.py folds DATA LOOK FOLD... [--set=8b|8c]  forward variants on dev folds
    python bench/round8.py pool FILE...            pooled table + paired tests of `folds` outputs

``ceiling`` and ``noise`` build the test subjects, raters and trial streams exactly as
``gaitloop simulate trials --subjects 10 --seed SEED`` does; they train and tune nothing. ``esterr``
uses training subjects held out of the fit (folds A–D = S-09…S-40 of a 40-subject study).
Each prints one JSON object.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from itertools import pairwise
from pathlib import Path

import numpy as np

from gaitloop.core.settings import SETTINGS, denormalise, normalise
from gaitloop.sim.baselines import JumpOracleRecommender, OracleRecommender
from gaitloop.sim.closed_loop import unseen_draw
from gaitloop.sim.protocols import SCENARIOS
from gaitloop.sim.trials import oracle_target, seeded_trial, summarise

STEP = np.array([s.step for s in SETTINGS])
LO, HI = np.array([s.lo for s in SETTINGS]), np.array([s.hi for s in SETTINGS])
FOLDS = {"A": range(9, 17), "B": range(17, 25), "C": range(25, 33), "D": range(33, 41)}
KEYS = ("reached", "apt", "improved", "not_degraded", "not_degraded_gt")


def _test_trials(seed: int, make: Callable) -> dict:
    """Summary of ``make(subject, k)`` on the 10 × 10 test trials of ``simulate trials --seed``."""
    subjects, profiles = unseen_draw(10, seed)
    trials = [seeded_trial(s, j, sc, make, profiles, seed, cap=20)
              for j, s in enumerate(subjects) for sc in SCENARIOS]
    m = summarise(trials)
    return {**{k: m[k] for k in KEYS}, "adaptations": sum(t.adaptations for t in trials)}


def ceiling(seed: int) -> dict:
    big = (99,) * len(SETTINGS)
    variants = {
        "oracle": lambda s, k: OracleRecommender(oracle_target(s)),
        "one_step_stop3": lambda s, k: JumpOracleRecommender(oracle_target(s), (1,) * 7),
        "oracle_jump": lambda s, k: JumpOracleRecommender(oracle_target(s)),
        "jump_uncapped_stop3": lambda s, k: JumpOracleRecommender(oracle_target(s), big),
        "jump_no_stop3": lambda s, k: JumpOracleRecommender(oracle_target(s), stop_when_rated=False),
    }
    return {"seed": seed, **{n: _test_trials(seed, mk) for n, mk in variants.items()}}


def noise(seed: int, sigmas: list[float]) -> dict:
    def maker(sigma: float) -> Callable:
        def make(s, k):
            b = np.random.default_rng(np.random.SeedSequence([seed, k, 999])).normal(0.0, 1.0, 7)
            return JumpOracleRecommender(np.clip(oracle_target(s) + sigma * b * STEP, LO, HI))
        return make
    return {"seed": seed, **{str(sg): _test_trials(seed, maker(sg)) for sg in sigmas}}


def esterr(data: str, fold: str) -> dict:
    import gaitloop.sim.dev_folds as dev
    from gaitloop.cli.sim import _load_dataset
    from gaitloop.core import forward
    from gaitloop.core.model import Hyperparameters
    from gaitloop.services.tidy import read_tidy
    from gaitloop.sim.physiology import ipg_settings, preferred_settings
    from gaitloop.sim.tuning import training_subjects

    rows: list[tuple[np.ndarray, ...]] = []
    now: dict = {}
    aim, trial, pooled = forward.target_step, dev.seeded_trial, forward.pooled_ipg

    def recording_pool(*a, **k):
        now["prior"] = pooled(*a, **k)  # the estimate before the ratings' update (normalised)
        return now["prior"]

    def recording_aim(est_norm, current, *a, **k):
        truth = ipg_settings(now["subject"])
        at_speed = np.array([spec.snap(float(v)) for spec, v in
                             zip(SETTINGS, preferred_settings(now["subject"], float(current[4])), strict=True)])
        est, prior = denormalise(np.asarray(est_norm)), denormalise(np.asarray(now["prior"]))
        rows.append(((est - truth) / STEP, (current - truth) / STEP, (prior - truth) / STEP,
                     (est - at_speed) / STEP, (prior - at_speed) / STEP))
        return aim(est_norm, current, *a, **k)

    def recording_trial(subject, *a, **k):
        now["subject"] = subject
        return trial(subject, *a, **k)

    forward.target_step, dev.seeded_trial, forward.pooled_ipg = recording_aim, recording_trial, recording_pool
    try:
        ds = _load_dataset(data)
        tables = read_tidy(data)
        subjects = {s.code: s for s in training_subjects(int(tables.metadata["seed"]), tables.subjects)}
        codes = [f"S-{i:02d}" for i in FOLDS[fold]]
        model = dev.fold_model(ds, Hyperparameters(), codes, members=0, seed=1)
        res = dev.run_fold(model, [subjects[c] for c in codes], {"default": {}}, seed=1)
    finally:
        forward.target_step, dev.seeded_trial, forward.pooled_ipg = aim, trial, pooled
    err = np.array([r[0] for r in rows])
    prior_err = np.array([r[2] for r in rows])
    gap = np.round(np.abs(np.array([r[1] for r in rows])))  # whole grid steps (both on the grid)

    def rms(mask: np.ndarray, e: np.ndarray = err) -> list[float | None]:
        return [round(float(np.sqrt(np.mean(e[mask[:, k], k] ** 2))), 2) if mask[:, k].any() else None
                for k in range(7)]
    m = summarise(res["default"])
    return {"fold": fold, "recommendations": len(rows), "rms_all": round(float(np.sqrt(np.mean(err ** 2))), 2),
            "rms": rms(np.ones_like(gap, bool)), "rms_gap_ge_2": rms(gap >= 2),
            "rms_gap_le_1": rms(gap <= 1),
            "prior_rms_all": round(float(np.sqrt(np.mean(prior_err ** 2))), 2),
            "prior_rms": rms(np.ones_like(gap, bool), prior_err),
            "prior_rms_gap_le_1": rms(gap <= 1, prior_err),
            # against the subject's physiological settings at the current treadmill speed
            # (speed itself excluded: there the target is the current speed by definition)
            "at_speed_rms": rms(np.ones_like(gap, bool), np.array([r[3] for r in rows])),
            "at_speed_prior_rms": rms(np.ones_like(gap, bool), np.array([r[4] for r in rows])),
            "trials": {k: m[k] for k in KEYS}}


def _cross_fit(Z: np.ndarray, Pn: np.ndarray, subj: np.ndarray, fit: Callable) -> np.ndarray:
    """Normalised IPG estimates (N, 7), each row predicted by ``fit(A, B, P_train)`` trained on
    the other subjects (5 folds of the sorted codes, round robin; columns standardised on the
    training rows), clipped to [0, 1]."""
    codes = np.unique(subj)
    est = np.zeros_like(Pn)
    for f in range(5):
        te = np.isin(subj, codes[f::5])
        mu, sd = Z[~te].mean(0), Z[~te].std(0)
        sd[sd < 1e-12] = 1.0
        est[te] = np.clip(fit((Z[~te] - mu) / sd, (Z[te] - mu) / sd, Pn[~te]), 0.0, 1.0)
    return est


def _ridge(l2: float) -> Callable:
    """Ridge as ``fit_ipg`` (penalty ``l2`` relative to N) for :func:`_cross_fit`."""
    def fit(A: np.ndarray, B: np.ndarray, P: np.ndarray) -> np.ndarray:
        m = P.mean(0)
        coef = np.linalg.solve(A.T @ A + l2 * len(A) * 1e-2 * np.eye(A.shape[1]), A.T @ (P - m))
        return m + B @ coef
    return fit


def _kernel_ridge(lam: float, gamma: float) -> Callable:
    """RBF kernel ridge (bandwidth scaled by the number of columns) for :func:`_cross_fit`."""
    def fit(A: np.ndarray, B: np.ndarray, P: np.ndarray) -> np.ndarray:
        def K(U, V):
            d2 = np.sum(U ** 2, 1)[:, None] + np.sum(V ** 2, 1)[None] - 2 * U @ V.T
            return np.exp(-gamma / U.shape[1] * d2)
        m = P.mean(0)
        return m + K(B, A) @ np.linalg.solve(K(A, A) + lam * np.eye(len(A)), P - m)
    return fit


def _errors(est: np.ndarray, P: np.ndarray, subj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(errors (N, 7), per-subject bias (7,)) in grid steps of physical estimates against P."""
    err = (est - P) / STEP
    bias = np.sqrt(np.mean([err[subj == c].mean(0) ** 2 for c in np.unique(subj)], axis=0))
    return err, bias


def offline(data: str, specs: list[str]) -> dict:
    """SPEC: ``lin:L2``, ``quad:L2``, ``inter:L2`` (ridge on [x48, s̃, height, mass] plus squared
    features / feature × setting products) or ``krr:LAMBDA:GAMMA`` (RBF kernel ridge)."""
    from gaitloop.cli.sim import _load_dataset
    from gaitloop.core.model import unique_conditions

    ds = _load_dataset(data)
    rows = unique_conditions(ds)
    X = np.asarray(ds.features, float)[rows].reshape(rows.size, -1)
    S, P = normalise(ds.settings[rows]), normalise(ds.physiological_of_rows()[rows])
    subj, body = np.asarray(ds.subject)[rows], ds.anthropometrics_of_rows()[rows]
    xs = (X - X.mean(0)) / X.std(0)
    base = np.hstack([X, S, body])
    extra = {"lin": base, "krr": base, "quad": np.hstack([base, xs ** 2]),
             "inter": np.hstack([base, (xs[:, :, None] * ((S - S.mean(0)) / S.std(0))[:, None, :])
                                 .reshape(len(X), -1)])}
    out = {}
    for spec in specs:
        kind, *args = spec.split(":")
        fit = _kernel_ridge(float(args[0]), float(args[1])) if kind == "krr" else _ridge(float(args[0]))
        est = denormalise(_cross_fit(extra[kind], P, subj, fit))
        err, bias = _errors(est, denormalise(P), subj)
        dev_true = (denormalise(P) - denormalise(S)) / STEP
        dev_est = (est - denormalise(S)) / STEP
        out[spec] = {"rms": np.sqrt((err ** 2).mean(0)).round(2).tolist(),
                     "bias": bias.round(2).tolist(),
                     "slope": [round(float(np.polyfit(dev_true[:, k], dev_est[:, k], 1)[0]), 2)
                               for k in range(7)]}
    return out


def waveform(data: str, bins: int = 20) -> dict:
    """Re-walk every condition of the simulated study DATA on the virtual Lokomat and compare the
    cross-fitted error of the ridge IPG estimator on [x48, s̃, height, mass] with the same plus the
    mean torque and power curves over the gait cycle (``bins`` bins, hip and knee, legs averaged)."""
    import csv

    from gaitloop.core.features import extract_features
    from gaitloop.core.settings import SETTING_KEYS
    from gaitloop.services.tidy import read_tidy
    from gaitloop.sim.physiology import ipg_settings
    from gaitloop.sim.plant import VirtualLokomat
    from gaitloop.sim.study import RATED_S, TRANSIENT_S
    from gaitloop.sim.tuning import training_subjects

    tables = read_tidy(data)
    subjects = {s.code: s for s in training_subjects(int(tables.metadata["seed"]), tables.subjects)}
    with open(Path(data) / "conditions.csv", newline="") as fh:
        conditions = list(csv.DictReader(fh))
    x48, curves, s_walk, ipg, subj, body = [], [], [], [], [], []
    for i, row in enumerate(conditions):
        sub = subjects[row["subject"]]
        u = np.array([float(row[k]) for k in SETTING_KEYS])
        rec = VirtualLokomat(sub, u, seed=50_000 + i).record(TRANSIENT_S + RATED_S)
        x48.append(np.asarray(extract_features(rec, skip_s=TRANSIENT_S).mean_legs()).reshape(-1))
        keep = rec.time >= TRANSIENT_S
        gi = rec.channels["gait_index"][keep]
        legs = []
        for side, clock in (("right", gi), ("left", np.mod(gi + 50.0, 100.0))):
            b = np.minimum((clock / 100.0 * bins).astype(int), bins - 1)
            n = np.maximum(np.bincount(b, None, bins), 1)
            legs.append(np.concatenate([np.bincount(b, rec.channels[f"{ch}_{side}"][keep], bins) / n
                                        for ch in ("hip_torque", "knee_torque", "hip_power", "knee_power")]))
        curves.append(np.mean(legs, axis=0))
        s_walk.append(u)
        ipg.append(ipg_settings(sub))
        subj.append(row["subject"])
        body.append([sub.height_m, sub.mass_kg])
    X, C, S, P = np.array(x48), np.array(curves), normalise(np.array(s_walk)), np.array(ipg)
    subj_a = np.array(subj)
    base = np.hstack([X, S, np.array(body)])
    out = {}
    for name, Z in (("paper_48", base), ("48_plus_curves", np.hstack([base, C]))):
        err, bias = _errors(denormalise(_cross_fit(Z, normalise(P), subj_a, _ridge(1.0))), P, subj_a)
        out[name] = {"rms": np.sqrt((err ** 2).mean(0)).round(2).tolist(),
                     "rms_mean": round(float(np.sqrt((err ** 2).mean(0)).mean()), 3),
                     "bias_mean": round(float(bias.mean()), 3)}
    return out


# round 8b (pre-registered before the runs; docs/recommender-round-8.md)
MAX_STEPS_VARIANTS = {"off": {}, "ms3": {"max_steps": (3, 3, 3, 3, 3, 3, 4)},
                      "ms4": {"max_steps": (4, 4, 4, 4, 4, 4, 5)}}
# round 8c (pre-registered before the runs): the posterior's prior sd in grid steps
PRIOR_SD_VARIANTS = {"off": {}, "sd035": {"posterior_sd": 0.35}, "sd075": {"posterior_sd": 0.75}}
VARIANT_SETS = {"8b": MAX_STEPS_VARIANTS, "8c": PRIOR_SD_VARIANTS}


def _per_trial(t) -> dict:
    from gaitloop.sim.pairing import trial_end
    from gaitloop.sim.trials import GT_TIE

    sums = [int(s.ratings.sum()) for s in t.steps]
    gts = [s.ground_truth for s in t.steps]
    pairs = list(pairwise(sums))
    gpairs = list(pairwise(gts))
    return {"subject": t.subject, "scenario": t.scenario, "reached_at": t.reached_at,
            "adaptations": len(pairs), "nd": sum(b >= a for a, b in pairs),
            "improved": sum(b > a for a, b in pairs),
            "gt_nd": sum(b <= a + GT_TIE for a, b in gpairs), "end": trial_end(t)}


def folds(data: str, look: int, names: list[str], variants: str = "8b") -> dict:
    from gaitloop.cli.sim import _load_dataset
    from gaitloop.core.model import Hyperparameters
    from gaitloop.services.tidy import read_tidy
    from gaitloop.sim.dev_folds import fold_model, run_fold
    from gaitloop.sim.tuning import training_subjects

    ds = _load_dataset(data)
    tables = read_tidy(data)
    subjects = {s.code: s for s in training_subjects(int(tables.metadata["seed"]), tables.subjects)}
    out: dict = {"look": look, "variants": variants, "folds": {}}
    for fold in names:
        codes = [f"S-{i:02d}" for i in FOLDS[fold]]
        model = fold_model(ds, Hyperparameters(), codes, members=0, seed=1)
        res = run_fold(model, [subjects[c] for c in codes], VARIANT_SETS[variants], seed=look)
        out["folds"][fold] = {n: [_per_trial(t) for t in tr] for n, tr in res.items()}
    return out


def pool(files: list[str]) -> dict:
    from scipy.stats import binomtest

    runs = [json.loads(Path(f).read_text()) for f in files]
    per: dict[str, list[dict]] = {}
    for run in runs:
        for fold in sorted(run["folds"]):
            for name, recs in run["folds"][fold].items():
                per.setdefault(name, []).extend({**r, "look": run["look"]} for r in recs)
    table = {}
    for name, recs in per.items():
        n_ad = sum(r["adaptations"] for r in recs)
        reached = [r for r in recs if r["reached_at"] is not None]
        table[name] = {"trials": len(recs), "reached": 100 * len(reached) / len(recs),
                       "apt": float(np.mean([r["reached_at"] for r in reached])),
                       "improved": 100 * sum(r["improved"] for r in recs) / n_ad,
                       "not_degraded": 100 * sum(r["nd"] for r in recs) / n_ad,
                       "not_degraded_gt": 100 * sum(r["gt_nd"] for r in recs) / n_ad,
                       "at_cap": 100 * sum(r["end"] == "cap" for r in recs) / len(recs),
                       "adaptations": n_ad}
    base = per["off"]
    for name, recs in per.items():
        if name == "off":
            continue
        pairs = list(zip(base, recs, strict=True))
        assert all((a["subject"], a["scenario"], a["look"]) == (b["subject"], b["scenario"], b["look"])
                   for a, b in pairs)
        only_v = sum(b["reached_at"] is not None and a["reached_at"] is None for a, b in pairs)
        only_o = sum(a["reached_at"] is not None and b["reached_at"] is None for a, b in pairs)

        def share(r):
            return r["nd"] / r["adaptations"] if r["adaptations"] else None
        up = sum(share(b) is not None and share(a) is not None and share(b) > share(a) for a, b in pairs)
        down = sum(share(b) is not None and share(a) is not None and share(b) < share(a) for a, b in pairs)
        table[name]["paired_reached"] = {"only_variant": only_v, "only_off": only_o,
                                         "p": float(binomtest(only_v, only_v + only_o).pvalue)
                                         if only_v + only_o else 1.0}
        table[name]["paired_nd_share"] = {"higher": up, "lower": down,
                                          "p": float(binomtest(up, up + down).pvalue) if up + down else 1.0}
    return table


def main(argv: list[str]) -> None:
    cmd, *rest = argv
    if cmd == "ceiling":
        out = ceiling(int(rest[0]))
    elif cmd == "noise":
        out = noise(int(rest[0]), [float(x) for x in rest[1:]])
    elif cmd == "esterr":
        out = esterr(rest[0], rest[1])
    elif cmd == "offline":
        out = offline(rest[0], rest[1:])
    elif cmd == "waveform":
        out = waveform(rest[0])
    elif cmd == "folds":  # folds DATA LOOK FOLD... [--set 8b|8c]
        sets = [a for a in rest if a.startswith("--set=")]
        args = [a for a in rest if not a.startswith("--set=")]
        out = folds(args[0], int(args[1]), args[2:], sets[0].split("=", 1)[1] if sets else "8b")
    elif cmd == "pool":
        out = pool(rest)
    else:
        raise SystemExit(__doc__)
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1:])
