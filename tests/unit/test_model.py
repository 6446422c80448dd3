"""Dataset validation, the trained model bundle, serialisation and the strategies."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gaitloop.core.control import Recommender, StepContext
from gaitloop.core.dataset import Dataset, DatasetError
from gaitloop.core.model import Hyperparameters, TrainedModel, train_model
from gaitloop.core.settings import SETTING_KEYS, SETTINGS
from gaitloop.core.strategies import MeanReversionRecommender, PaperRecommender, RandomRecommender
from gaitloop.core.synthetic import synthetic_study


@pytest.fixture(scope="module")
def study() -> Dataset:
    return synthetic_study(n_subjects=4, raters=2, seed=5)


@pytest.fixture(scope="module")
def model(study: Dataset) -> TrainedModel:
    return train_model(study, Hyperparameters(levels=2))


def test_dataset_helpers(study: Dataset) -> None:
    assert len(study) == 4 * 32 * 2
    assert study.stacked().shape == (256, 48)
    assert study.subjects() == ["S01", "S02", "S03", "S04"]
    sub = study.subset(study.subject == "S02")
    assert sub.subjects() == ["S02"] and set(sub.physiological) == {"S02"}
    assert len(study.subset([0, 1, 2])) == 3


def _fields(study: Dataset) -> dict[str, object]:
    return {"features": study.features, "settings": study.settings, "ratings": study.ratings,
            "subject": study.subject, "condition": study.condition, "rater": study.rater,
            "physiological": study.physiological}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda f: f.update(features=f["features"][:, :3]), "features must have shape"),
        (lambda f: f.update(settings=f["settings"][:-1]), "settings must have shape"),
        (lambda f: f.update(ratings=np.where(f["ratings"] == 1, 0, f["ratings"])), "integers 1..3"),
        (lambda f: f.update(physiological={}), "no physiological settings"),
        (lambda f: f.update(features=np.where(np.arange(256)[:, None, None] == 7, np.nan, f["features"])), "row 7"),
        (lambda f: f.update(settings=f["settings"] + np.r_[100.0, np.zeros(6)]), "outside the device range"),
    ],
)
def test_dataset_validation(study: Dataset, change, message: str) -> None:  # type: ignore[no-untyped-def]
    f = _fields(study)
    change(f)
    with pytest.raises(DatasetError, match=message):
        Dataset(**f)  # type: ignore[arg-type]


def test_train_model_progress_and_metadata(study: Dataset) -> None:
    seen: list[tuple[float, str]] = []
    m = train_model(study, Hyperparameters(levels=3), progress=lambda f, msg: seen.append((f, msg)))
    assert seen[-1][0] == 1.0 and all(0 <= f <= 1 for f, _ in seen)
    assert m.meta["n_samples"] == 256 and m.meta["n_conditions"] == 128
    assert len(m.rewards) == 4 and m.steady_state.M.shape == (7, 48)
    for rm in m.rewards:
        assert np.linalg.eigvalsh(rm.W).max() <= -rm.eps


def test_round_trip_is_lossless_and_json(model: TrainedModel, study: Dataset) -> None:
    text = json.dumps(model.to_dict())
    again = TrainedModel.from_dict(json.loads(text))
    for a, b in zip(model.rewards, again.rewards, strict=True):
        np.testing.assert_array_equal(a.W, b.W)
        assert a.b == b.b
    np.testing.assert_array_equal(model.steady_state.M, again.steady_state.M)
    np.testing.assert_array_equal(model.scaler.std, again.scaler.std)
    assert again.hyper == model.hyper
    r1 = model.recommend(study.features[5], study.settings[5])
    r2 = again.recommend(study.features[5], study.settings[5])
    np.testing.assert_array_equal(r1.delta, r2.delta)


def test_model_recommends_towards_physiological(model: TrainedModel, study: Dataset) -> None:
    # far from s^ex in knee ROM only: the recommendation should mostly go back
    right = 0
    rows = [i for i, c in enumerate(study.condition) if int(c) == 28][::2]  # knee ROM −15°
    for i in rows:
        rec = model.recommend(study.features[i], study.settings[i])
        right += rec.setting == "knee_rom" and rec.direction == 1
    assert right >= len(rows) // 2


def test_strategies_share_the_interface(model: TrainedModel, study: Dataset) -> None:
    ctx = StepContext(features=study.features[3], settings=study.settings[3], locked=frozenset({"bws"}))
    mean = np.mean(list(study.physiological.values()), axis=0)
    for strat in (PaperRecommender(model), MeanReversionRecommender(mean), RandomRecommender(1)):
        assert isinstance(strat, Recommender)
        rec = strat.recommend(ctx)
        assert rec.strategy == strat.name
        assert rec.setting != "bws"
        changed = np.flatnonzero(rec.proposed != rec.current)
        assert len(changed) == (0 if rec.stop else 1)


def test_mean_reversion_rules() -> None:
    target = np.array([41.0, 2.0, 56.0, 2.0, 2.0, 0.55, 35.0])
    s = target.copy()
    s[SETTING_KEYS.index("hip_rom")] = 47.0  # 6/36 of the range away
    s[SETTING_KEYS.index("speed")] = 2.5  # 0.5/2.5 of the range away: largest
    ctx = StepContext(features=np.zeros((4, 12)), settings=s)
    rec = MeanReversionRecommender(target).recommend(ctx)
    assert (rec.setting, rec.direction) == ("speed", -1)
    near = target + np.array([s.step for s in SETTINGS]) * 0.4
    assert MeanReversionRecommender(target).recommend(StepContext(np.zeros((4, 12)), near)).stop


def test_random_is_seeded_and_valid() -> None:
    s = np.array([s.lo for s in SETTINGS])  # everything at the bottom: only increases possible
    ctx = StepContext(features=np.zeros((4, 12)), settings=s)
    a = [RandomRecommender(7).recommend(ctx).setting for _ in range(3)]
    b = [RandomRecommender(7).recommend(ctx).setting for _ in range(3)]
    assert a == b
    assert all(RandomRecommender(k).recommend(ctx).direction == 1 for k in range(10))


def test_hyperparameter_validation() -> None:
    with pytest.raises(ValueError, match="levels"):
        Hyperparameters(levels=4)
    with pytest.raises(ValueError, match="alpha"):
        Hyperparameters(alpha=0)
    assert Hyperparameters.from_dict(Hyperparameters().to_dict()) == Hyperparameters()
