"""The core closed loop with a plant and a rater that are not gaitloop's: a 120 Hz robot whose
features are a nonlinear function of the settings, and a rater with its own thresholds (the
worst-seen setting decides, and it reports observations). Data from the plant goes in through
Dataset.from_frame, the model is trained without a database, and the loop runs with the shipped
strategy, the paper's law and a reference strategy."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from gaitloop.library import (
    FRAME_FEATURE_COLUMNS,
    PHASE_CODES,
    SETTING_KEYS,
    SETTINGS,
    Dataset,
    ForwardRecommender,
    HasGroundTruth,
    MeanReversionRecommender,
    PaperRecommender,
    Plant,
    Rater,
    Recording,
    channel_name,
    extract_features,
    run_loop,
    table7,
    to_records,
    train,
)

LO = np.array([s.lo for s in SETTINGS])
HI = np.array([s.hi for s in SETTINGS])
STEP = np.array([s.step for s in SETTINGS])
WALK_S, SKIP_S = 16.0, 1.0


class BentPlant:
    """Features bend with the settings: the knee angle is a clipped power of the hip phase, the
    torques a tanh of the squared gaps, the cadence the product of the two speeds."""

    def __init__(self, preferred: np.ndarray, seed: int) -> None:
        self.preferred = np.asarray(preferred, dtype=float)
        self.rng = np.random.default_rng(seed)
        self.walks = 0

    def walk(self, settings: np.ndarray, seconds: float) -> Recording:
        self.walks += 1
        s = np.asarray(settings, dtype=float)
        t = np.arange(int(seconds * 120)) / 120
        phase = (t * 0.9 * np.sqrt(s[4] * s[5] + 0.2)) % 1.0
        g = (s - self.preferred) / (HI - LO)
        ch = {"gait_index": 100.0 * phase}
        for side, shift in (("right", 0.0), ("left", 0.5)):
            w = 2 * np.pi * (phase + shift)
            hip = np.radians(s[1] + 0.5 * s[0] * np.sin(w) ** 3)
            knee = np.radians(s[3] + s[2] * np.clip(np.sin(w / 2) ** 2, 0, 1) ** (1 + g[2] ** 2))
            ch[channel_name("hip", "angle", side)] = hip
            ch[channel_name("knee", "angle", side)] = knee
            ch[channel_name("hip", "torque", side)] = (
                30 * np.tanh(8 * (g[0] ** 2 + g[1] * abs(g[1]))) * np.cos(w)
                + 15 * np.tanh(6 * g[6]) + self.rng.normal(0, 0.3, t.size))
            ch[channel_name("knee", "torque", side)] = (
                25 * np.tanh(8 * (g[2] ** 2 - g[3] * abs(g[3]))) * np.sin(w)
                + 10 * np.exp(3 * g[4]) + self.rng.normal(0, 0.3, t.size))
        return Recording(120.0, ch)


class TruthfulBentPlant(BentPlant):
    def ground_truth(self, settings: np.ndarray) -> float:
        return float(np.abs((np.asarray(settings) - self.preferred) / STEP).sum())


class MaxRater:
    """Rates each phase by its worst setting (grid steps off, weighted): 3 below 0.6, 2 below
    1.8, else 1; notices the setting furthest off as an observation."""

    EMPHASIS = np.array([[1.0, .5, .2, .2, .6, .4, .8], [.3, .3, 1., .6, .4, .4, 1.],
                         [.8, .8, .3, .3, 1., .6, .2], [.2, .3, .8, 1., .3, .8, .3]])

    def __init__(self, preferred: np.ndarray, seed: int, noise: float = 0.15) -> None:
        self.preferred = np.asarray(preferred, dtype=float)
        self.rng, self.noise = np.random.default_rng(seed), noise
        self.settings: np.ndarray | None = None
        self.finals = 0

    def _off(self) -> np.ndarray:
        return (self.settings - self.preferred) / STEP

    def rate(self, settings: np.ndarray) -> np.ndarray:
        self.settings = np.asarray(settings, dtype=float).copy()
        worst = (self.EMPHASIS * np.abs(self._off())).max(axis=1)
        worst = worst + self.rng.normal(0, self.noise, 4) * (self.noise > 0)
        return np.where(worst < 0.6, 3, np.where(worst < 1.8, 2, 1))

    def observations(self) -> dict[str, float]:
        k = int(np.argmax(np.abs(self._off())))
        return {} if self._off()[k] == 0 else {f"{SETTING_KEYS[k]} off": 0.5}

    def respond(self, setting: str, direction: int) -> str:
        off = self._off()[SETTING_KEYS.index(setting)]
        if abs(off) < 0.5:
            return "unsure"
        return "agree" if off * direction < 0 else "disagree"

    def judge_final(self) -> bool:
        self.finals += 1
        return bool(np.all(self.rate(self.settings) == 3))


class Spy:
    """A strategy that records each context it is given and defers to ``inner``."""

    def __init__(self, inner) -> None:
        self.inner, self.name, self.seen = inner, inner.name, []

    def recommend(self, ctx):
        self.seen.append(ctx)
        return self.inner.recommend(ctx)


def _preferred(rng: np.random.Generator) -> np.ndarray:
    mid = np.array([40.0, 3.0, 55.0, 4.0, 2.0, 0.5, 35.0])
    return np.clip(mid + STEP * rng.integers(-3, 4, 7), LO, HI)


@pytest.fixture(scope="module")
def model():
    """Trained on a study of the bent plant, entered as a tidy frame."""
    rng = np.random.default_rng(12)
    rows, subjects = [], []
    for i in range(5):
        pref = _preferred(rng)
        subjects.append({"subject": f"B{i}", **{f"ipg_{k}": v for k, v in zip(SETTING_KEYS, pref,
                                                                             strict=True)}})
        plant, raters = BentPlant(pref, seed=i), [MaxRater(pref, 50 + i), MaxRater(pref, 90 + i)]
        for c in range(22):
            s = pref if c == 0 else np.clip(pref + STEP * rng.integers(-4, 5, 7) * (rng.random(7) < .3),
                                            LO, HI)
            x = extract_features(plant.walk(s, WALK_S), skip_s=SKIP_S).mean_legs().reshape(-1)
            for r, rater in enumerate(raters):
                rows.append({"subject": f"B{i}", "condition": f"c{c}", "rater": f"r{r}",
                             **dict(zip(SETTING_KEYS, s, strict=True)),
                             **dict(zip(PHASE_CODES, rater.rate(s), strict=True)),
                             **dict(zip(FRAME_FEATURE_COLUMNS, x, strict=True))})
    data = Dataset.from_frame(pd.DataFrame(rows), pd.DataFrame(subjects))
    assert len(data) == 5 * 22 * 2
    return train(data, members=2, seed=1)


def test_the_toys_are_a_plant_and_a_rater():
    pref = _preferred(np.random.default_rng(0))
    assert isinstance(BentPlant(pref, 0), Plant) and not isinstance(BentPlant(pref, 0), HasGroundTruth)
    assert isinstance(TruthfulBentPlant(pref, 0), HasGroundTruth)
    assert isinstance(MaxRater(pref, 0), Rater)


@pytest.mark.parametrize("which", ["forward", "paper"])
def test_the_bent_plant_runs_through_the_loop(model, which):
    rng = np.random.default_rng(33)
    trials, spies = [], []
    for i in range(3):
        pref = _preferred(rng)
        start = np.clip(pref + STEP * np.array([3, 0, -4, 0, 0, 0, 2]), LO, HI)
        strategy = Spy(ForwardRecommender(model) if which == "forward" else PaperRecommender(model))
        plant, rater = BentPlant(pref, 200 + i), MaxRater(pref, 300 + i)
        trial = run_loop(plant, rater, strategy, start, cap=6, subject=f"Z{i}", scenario="s",
                         body=(1.7, 65.0), walk_s=WALK_S, transient_s=SKIP_S)
        assert plant.walks == len(trial.steps) <= 7
        trials.append(trial)
        spies.append(strategy)
    for trial, spy in zip(trials, spies, strict=True):
        assert trial.recommender == which and len(spy.seen) == min(len(trial.steps), 6)
        for k, ctx in enumerate(spy.seen):
            step = trial.steps[k]
            np.testing.assert_array_equal(ctx.settings, step.settings)
            np.testing.assert_array_equal(ctx.ratings, step.ratings)
            assert ctx.step_index == k and len(ctx.history) == k
            assert (ctx.height_m, ctx.mass_kg) == (1.7, 65.0)
            assert ctx.features.shape == (4, 12)
        for a, b in zip(trial.steps, trial.steps[1:], strict=False):
            moved = np.flatnonzero(a.settings != b.settings)
            assert [SETTING_KEYS[j] for j in moved] == [a.setting]
            assert np.sign(b.settings[moved[0]] - a.settings[moved[0]]) == a.direction
            assert a.response in ("agree", "disagree", "unsure")
        assert all(s.ground_truth is None for s in trial.steps)
    records = to_records(trials)
    for rec, trial in zip(records, trials, strict=True):
        assert [s.ratings_sum for s in rec.steps] == [float(s.ratings.sum()) for s in trial.steps]
    overall = table7(records)["overall"]
    assert overall["trials"] == 3
    assert overall["adaptations"] == sum(len(t.steps) - 1 for t in trials)
    assert overall["agree"] + overall["disagree"] + overall["unsure"] == overall["adaptations"]
    assert overall["adaptations"] > 0  # the strategy did move, so the checks above saw steps


def test_stepping_to_the_preferred_settings_reaches_the_raters_physiological_gait():
    """A strategy that knows the answer walks one grid step at a time to it and stops there; the
    noise-free rater then rates all 3, and the loop marks the trial reached at that step."""
    rng = np.random.default_rng(5)
    for i in range(3):
        pref = _preferred(rng)
        start = np.clip(pref + STEP * rng.integers(-2, 3, 7), LO, HI)
        plant, rater = TruthfulBentPlant(pref, i), MaxRater(pref, i, noise=0.0)
        trial = run_loop(plant, rater, MeanReversionRecommender(pref), start, cap=40,
                         walk_s=WALK_S, transient_s=SKIP_S)
        grid_steps = int(round(np.abs((start - pref) / STEP).sum()))
        assert trial.adaptations == grid_steps == len(trial.steps) - 1
        assert trial.steps[-1].stop and trial.steps[-1].physiological
        np.testing.assert_allclose(trial.steps[-1].settings, pref)
        assert [s.ground_truth for s in trial.steps] == [plant.ground_truth(s.settings)
                                                         for s in trial.steps]
        assert trial.reached_at == next(s.index for s in trial.steps if (s.ratings == 3).all())
        assert rater.finals == 0  # all four rated 3 at the stop: no second look


class _StopNow:
    name = "stop_now"

    def __init__(self, model) -> None:
        self.model = model

    def recommend(self, ctx):
        return replace(PaperRecommender(self.model).recommend(ctx), setting=None, direction=0,
                       stop=True)


def test_a_stop_short_of_all_threes_asks_the_rater_once_more(model):
    pref = _preferred(np.random.default_rng(9))
    start = np.clip(pref + STEP * 4, LO, HI)
    rater = MaxRater(pref, 1, noise=0.0)
    trial = run_loop(BentPlant(pref, 1), rater, _StopNow(model), start, walk_s=WALK_S,
                     transient_s=SKIP_S)
    assert len(trial.steps) == 1 and trial.steps[0].stop
    assert rater.finals == 1 and trial.steps[0].physiological is False


def test_a_recommendation_without_proposed_settings_is_refused(model):
    class NoTarget:
        name = "no_target"

        def recommend(self, ctx):
            return replace(PaperRecommender(model).recommend(ctx), setting="speed", direction=1,
                           stop=False, proposed=None)

    pref = _preferred(np.random.default_rng(2))
    with pytest.raises(ValueError, match="no_target: recommendation without proposed settings"):
        run_loop(BentPlant(pref, 0), MaxRater(pref, 0), NoTarget(), pref, walk_s=WALK_S,
                 transient_s=SKIP_S)
