"""Issue 9, round 9 (docs/recommender-round-9.md): how much the therapist's ratings can tell
about the subject's IPG. A research script, not a benchmark (``make bench`` runs ``bench_*.py``).

    python bench/round9.py info DATA FOLD [REPS]   posterior error after n rated probe visits
    python bench/round9.py sensitivity DATA FOLD   rating sum at 0, ±1, ±2 grid steps off the IPG
    python bench/round9.py observations DATA       Table VI observations noticed 1–2 steps off the IPG
    python bench/round9.py folds DATA LOOK FOLD... [--set=9|9x|9b]  forward's ``aim`` variants
    python bench/round9.py stop11 DATA LOOK FOLD   forward stopping once the ratings sum is ≥ 11
    python bench/round9.py bysum DATA LOOK FOLD    forward's adaptations by the ratings sum before
    python bench/round9.py moves DATA LOOK FOLD    adaptations per setting and end gaps, off vs rating
    python bench/round9.py pool FILE...            pooled table + paired tests (bench/round8.py)

``info`` takes the development fold's subjects (held out of the fit, folds A–D = S-09…S-40 of a
40-subject study), estimates each one's IPG from two walks at its own IPG (the prior, as
``forward`` has it near the end of a trial), then lets a virtual therapist rate n visits laid out
by a probe design around that estimate, and reports the error of the round-6 posterior MAP
(``core.ipg_posterior``) in grid steps. The designs are fixed in advance, not chosen from the
ratings, so the numbers bound what a fixed probing schedule of that length can give; an adaptive
schedule can do better only by where it puts the visits, not by what a visit can say. Prints one
JSON object.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from gaitloop.core.settings import SETTINGS, denormalise, normalise

STEP = np.array([s.step for s in SETTINGS])
LO, HI = np.array([s.lo for s in SETTINGS]), np.array([s.hi for s in SETTINGS])
FOLDS = {"A": range(9, 17), "B": range(17, 25), "C": range(25, 33), "D": range(33, 41)}
NS = (1, 4, 8, 15, 29)


def _snap(u: np.ndarray) -> np.ndarray:
    return np.array([spec.snap(float(v)) for spec, v in zip(SETTINGS, u, strict=True)])


def _training_subjects(data: str) -> dict:
    """The study's training subjects by code, regenerated from its seed."""
    from gaitloop.services.tidy import read_tidy
    from gaitloop.sim.tuning import training_subjects

    tables = read_tidy(data)
    return {s.code: s for s in training_subjects(int(tables.metadata["seed"]), tables.subjects)}


def _fold(data: str, fold: str) -> tuple:
    """(paper model + forward bundle refitted without the fold, the fold's subjects)."""
    from gaitloop.cli.sim import _load_dataset
    from gaitloop.core.model import Hyperparameters
    from gaitloop.sim.dev_folds import fold_model

    subjects = _training_subjects(data)
    codes = [f"S-{i:02d}" for i in FOLDS[fold]]
    model = fold_model(_load_dataset(data), Hyperparameters(), codes, members=0, seed=1)
    return model, [subjects[c] for c in codes]


def _design(name: str, base: np.ndarray, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """n visit settings (physical, on the grid, in range) around ``base``; the first is base."""
    out = [base.copy()]
    k = 0
    while len(out) < n:
        u = base.copy()
        if name == "repeat":
            pass
        elif name in ("axis1", "axis2"):
            size = 1 if name == "axis1" else 2
            j, sign = (k // 2) % 7, (1 if k % 2 == 0 else -1)
            u[j] += sign * size * STEP[j]
        elif name == "random2":
            js = rng.choice(7, 2, replace=False)
            u[js] += rng.choice([-1, 1], 2) * STEP[js]
        else:
            raise ValueError(name)
        out.append(np.clip(u, LO, HI))
        k += 1
    return out


def info(data: str, fold: str, reps: int = 3) -> dict:
    from gaitloop.core.features import extract_features
    from gaitloop.core.ipg_posterior import posterior_ipg
    from gaitloop.sim.physiology import ipg_settings
    from gaitloop.sim.plant import VirtualLokomat
    from gaitloop.sim.study import RATED_S, TRANSIENT_S
    from gaitloop.sim.subjects import chart_body
    from gaitloop.sim.therapist import VirtualTherapist, sample_raters, view_walk

    model, fold_subjects = _fold(data, fold)
    bundle = model.forward
    lik, ipg = bundle.posterior, bundle.ipg
    profiles = sample_raters(2, np.random.default_rng(np.random.SeedSequence([1, 6160])))
    designs = ("repeat", "axis1", "axis2", "random2")
    # prior sd of the IPG, and the rater-bias nuisance sd (latent units) or None
    priors = {"fitted": (lik.sd, None), "wide": (np.full(7, 2.0), None),
              "fitted+bias0.5": (lik.sd, 0.5), "fitted+bias1": (lik.sd, 1.0)}
    err: dict[str, list[np.ndarray]] = {}
    prior_err, rated3 = [], []
    for s in fold_subjects:
        code = s.code
        p = ipg_settings(s)
        body = chart_body(s)
        for r, prof in enumerate(profiles):
            for rep in range(reps):
                key = [int(code.split("-")[-1]), r, rep, 9090]
                rng = np.random.default_rng(np.random.SeedSequence(key))
                start = _snap(p)
                plant = VirtualLokomat(s, start, seed=int(rng.integers(1 << 30)))
                est = []
                for _ in range(2):
                    plant.set_settings(start)
                    x = extract_features(plant.record(TRANSIENT_S + RATED_S), skip_s=TRANSIENT_S).mean_legs()
                    est.append(ipg.predict(model.scale(np.asarray(x, float)).reshape(-1),
                                           normalise(start), body))
                prior = denormalise(np.mean(est, axis=0))
                prior_err.append((prior - p) / STEP)
                base = _snap(prior)
                for di, dname in enumerate(designs):
                    drng = np.random.default_rng(np.random.SeedSequence(key + [100 + di]))
                    ther = VirtualTherapist(prof, np.random.default_rng(np.random.SeedSequence(key + [1])))
                    walk = np.random.default_rng(np.random.SeedSequence(key + [2]))
                    visits = []
                    for u in _design(dname, base, max(NS), drng):
                        rt = ther.rate(view_walk(s, u, walk))
                        visits.append((u, rt))
                        if dname == "repeat":
                            rated3.append(bool(np.all(rt == 3)))
                    for n in NS:
                        for pname, (sd, bsd) in priors.items():
                            q = posterior_ipg(lik, prior, sd, visits[:n], bias_sd=bsd)
                            err.setdefault(f"{dname}/{n}/{pname}", []).append((q - p) / STEP)

    def summary(e: list[np.ndarray]) -> dict:
        a = np.array(e)
        return {"rms_all": round(float(np.sqrt(np.mean(a ** 2))), 3),
                "rms": [round(float(v), 2) for v in np.sqrt(np.mean(a ** 2, axis=0))]}
    return {"fold": fold, "cases": len(prior_err), "prior": summary(prior_err),
            "prior_sd": [round(float(v), 2) for v in lik.sd],
            "base_all_rated_3": round(float(np.mean(rated3)), 3),
            "posterior": {k: summary(v) for k, v in err.items()}}


def sensitivity(data: str, fold: str, walks: int = 40) -> dict:
    """Mean and sd of the ratings sum (4..12) and the share of walks rated all 3, at the
    subject's grid-snapped IPG and at 1 and 2 grid steps either side of it in one setting at a
    time (fold subjects, two raters, ``walks`` bouts each; ratings only, no recording)."""
    from gaitloop.sim.physiology import ipg_settings
    from gaitloop.sim.therapist import VirtualTherapist, sample_raters, view_walk

    subjects = _training_subjects(data)
    profiles = sample_raters(2, np.random.default_rng(np.random.SeedSequence([1, 6160])))
    offsets = (-2, -1, 0, 1, 2)
    sums = np.zeros((len(FOLDS[fold]), 7, len(offsets), 2 * walks))
    for a, i in enumerate(FOLDS[fold]):
        s = subjects[f"S-{i:02d}"]
        base = _snap(ipg_settings(s))
        for k in range(7):
            for b, o in enumerate(offsets):
                u = base.copy()
                u[k] += o * STEP[k]
                u = np.clip(u, LO, HI)
                for r, prof in enumerate(profiles):
                    key = [i, k, b, r, 7070]
                    ther = VirtualTherapist(prof, np.random.default_rng(np.random.SeedSequence(key)))
                    walk = np.random.default_rng(np.random.SeedSequence(key + [1]))
                    for w in range(walks):
                        sums[a, k, b, r * walks + w] = ther.rate(view_walk(s, u, walk)).sum()
    out = {}
    for k, spec in enumerate(SETTINGS):
        x = sums[:, k]  # (subjects, offsets, walks)
        at = x[:, offsets.index(0)]
        out[spec.key] = {
            str(o): {"mean_sum": round(float(x[:, b].mean()), 2),
                     # drop of the mean sum from the IPG, per subject, then averaged
                     "drop": round(float((at.mean(1) - x[:, b].mean(1)).mean()), 2),
                     "within_sd": round(float(x[:, b].std(1).mean()), 2),
                     "all_3": round(float((x[:, b] == 12).mean()), 3)}
            for b, o in enumerate(offsets)}
    return {"fold": fold, "walks_per_point": 2 * walks, "settings": out}


def observations(data: str, walks: int = 10) -> dict:
    """Share of walks 1–2 grid steps off the IPG (one setting at a time; folds A and B, two
    raters) in which the virtual therapist notices any Table VI observation, and in which a noticed
    observation's Table VI rule names the right fix (that setting back towards the IPG) or the
    wrong one (further away)."""
    from gaitloop.sim.physiology import ipg_settings
    from gaitloop.sim.protocols import HEURISTIC_RULES
    from gaitloop.sim.therapist import VirtualTherapist, sample_raters, view_walk

    subjects = _training_subjects(data)
    profiles = sample_raters(2, np.random.default_rng(np.random.SeedSequence([1, 6160])))
    out: dict = {}
    for k, spec in enumerate(SETTINGS):
        out[spec.key] = {}
        for o in (-2, -1, 1, 2):
            seen = right = wrong = n = 0
            for i in [*FOLDS["A"], *FOLDS["B"]]:
                s = subjects[f"S-{i:02d}"]
                u = _snap(ipg_settings(s))
                u[k] += o * STEP[k]
                u = np.clip(u, LO, HI)
                for r, prof in enumerate(profiles):
                    ther = VirtualTherapist(prof, np.random.default_rng([i, k, o + 5, r]))
                    walk = np.random.default_rng([i, k, o + 5, r, 1])
                    for _ in range(walks):
                        noticed = ther.observation_salience(view_walk(s, u, walk))
                        fixes = {f for name in noticed for f in HEURISTIC_RULES[name]}
                        n += 1
                        seen += bool(noticed)
                        right += (spec.key, -int(np.sign(o))) in fixes
                        wrong += (spec.key, int(np.sign(o))) in fixes
            out[spec.key][str(o)] = {"any": round(seen / n, 3), "right_fix": round(right / n, 3),
                                     "wrong_fix": round(wrong / n, 3)}
    return {"walks_per_point": 16 * 2 * walks, "settings": out}


def stop11(data: str, look: int, fold: str) -> dict:
    """Exploratory: ``forward`` as it is, but stopping once the ratings sum has been ≥ 11 (three
    phases rated 3, one 2) on more than ``after`` consecutive visits (after = 0, 1, 2); the
    therapist then watches the final settings once more (``run_trial``)."""
    from gaitloop.core.forward import ForwardRecommender
    from gaitloop.core.recommendation import Recommendation
    from gaitloop.core.settings import as_array
    from gaitloop.sim.dev_folds import run_fold
    from gaitloop.sim.trials import summarise

    model, fold_subjects = _fold(data, fold)

    class Stop11:
        name = "forward"

        def __init__(self, after: int) -> None:
            self.rec = ForwardRecommender(model, model.forward.config, ensemble=False)
            self.after = after

        def recommend(self, ctx):
            sums = [int(np.sum(v.ratings)) for v in ctx.history if v.ratings is not None]
            run = 0
            for v in reversed([*sums, int(np.sum(ctx.ratings))]):
                if v < 11:
                    break
                run += 1
            if run > self.after:
                cur = as_array(ctx.settings)
                return Recommendation(None, 0, True, np.zeros(7), cur, cur, strategy="forward",
                                      reason="converged")
            return self.rec.recommend(ctx)

    extra = {f"s11_after{a}": (lambda s, k, a=a: Stop11(a)) for a in (0, 1, 2)}
    res = run_fold(model, fold_subjects, {"off": {}}, seed=look, extra=extra)
    keys = ("reached", "apt", "improved", "not_degraded", "not_degraded_gt")
    return {"look": look, "fold": fold,
            **{n: {**{k: summarise(tr)[k] for k in keys}, "adaptations": sum(t.adaptations for t in tr)}
               for n, tr in res.items()}}


def bysum(data: str, look: int, fold: str) -> dict:
    """``forward``'s adaptations on a development fold by the ratings sum before them: how many,
    and the share after which the sum did not fall (not degraded)."""
    from gaitloop.sim.dev_folds import run_fold

    model, fold_subjects = _fold(data, fold)
    res = run_fold(model, fold_subjects, {"off": {}}, seed=look)
    counts: dict[int, list[int]] = {}
    for t in res["off"]:
        for a, b in zip(t.steps[:-1], t.steps[1:], strict=True):
            c = counts.setdefault(int(a.ratings.sum()), [0, 0])
            c[0] += 1
            c[1] += int(b.ratings.sum()) >= int(a.ratings.sum())
    return {"look": look, "fold": fold,
            "from_sum": {str(k): {"adaptations": n, "not_degraded": round(100 * nd / n, 1)}
                         for k, (n, nd) in sorted(counts.items())}}


def moves(data: str, look: int, fold: str) -> dict:
    """Adaptations per setting and the mean |gap| to the IPG at the end of the trial (grid steps),
    per setting, for ``off`` and ``aim = "rating"`` on a development fold."""
    from gaitloop.sim.dev_folds import run_fold
    from gaitloop.sim.physiology import ipg_settings

    model, fold_subjects = _fold(data, fold)
    by_code = {s.code: s for s in fold_subjects}
    res = run_fold(model, fold_subjects, {"off": {}, "rating": {"aim": "rating"}}, seed=look)
    out: dict = {"look": look, "fold": fold}
    for name, trials in res.items():
        moved = [st.setting for t in trials for st in t.steps if st.setting]
        end = np.array([np.abs((t.steps[-1].settings - ipg_settings(by_code[t.subject])) / STEP)
                        for t in trials])
        out[name] = {"adaptations": {sp.key: moved.count(sp.key) for sp in SETTINGS},
                     "end_gap": {sp.key: round(float(v), 2) for sp, v in zip(SETTINGS, end.mean(0),
                                                                             strict=True)}}
    return out


# round 9 (pre-registered before the looks 1 and 2): how the step towards the IPG is chosen
AIM_VARIANTS = {"off": {}, "rating": {"aim": "rating"},
                "rating_stop": {"aim": "rating", "aim_fallback": "stop"}}
# round 9b: the gap rule far from the estimate, the ratings' view near it (exploratory look 101)
AIM_NEAR = {"off": {}, "near15": {"aim": "rating", "aim_near": 1.5},
            "near2": {"aim": "rating", "aim_near": 2.0},
            "near2_stop": {"aim": "rating", "aim_near": 2.0, "aim_fallback": "stop"}}
# the exploratory look before the pre-registration (look 101, folds A and B)
AIM_EXPLORED = {"off": {}, "rating_sd05": {"aim": "rating", "aim_sd": 0.5},
                "rating_sd03": {"aim": "rating", "aim_sd": 0.3},
                "rating_stop001": {"aim": "rating", "aim_fallback": "stop", "aim_min_gain": 0.01},
                "rating_stop0": {"aim": "rating", "aim_fallback": "stop", "aim_min_gain": 0.0},
                "rating_sd05_stop001": {"aim": "rating", "aim_sd": 0.5, "aim_fallback": "stop",
                                        "aim_min_gain": 0.01}}


def main(argv: list[str]) -> None:
    cmd, *rest = argv
    if cmd == "info":
        out = info(rest[0], rest[1], *(int(v) for v in rest[2:3]))
    elif cmd == "sensitivity":
        out = sensitivity(rest[0], rest[1])
    elif cmd == "observations":
        out = observations(rest[0])
    elif cmd == "moves":
        out = moves(rest[0], int(rest[1]), rest[2])
    elif cmd == "bysum":
        out = bysum(rest[0], int(rest[1]), rest[2])
    elif cmd == "stop11":
        out = stop11(rest[0], int(rest[1]), rest[2])
    elif cmd in ("folds", "pool"):
        import round8  # bench/ is on sys.path when run as a script

        round8.VARIANT_SETS.update({"9": AIM_VARIANTS, "9x": AIM_EXPLORED, "9b": AIM_NEAR})
        sets = [a.split("=", 1)[1] for a in rest if a.startswith("--set=")]
        args = [a for a in rest if not a.startswith("--set=")]
        out = (round8.folds(args[0], int(args[1]), args[2:], sets[0] if sets else "9")
               if cmd == "folds" else round8.pool(args))
    else:
        raise SystemExit(__doc__)
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1:])
