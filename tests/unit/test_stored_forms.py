"""Typed stored forms (gaitloop.core.stored): a model stored by the code before them still loads
to identical arrays and recommendations, and writes back byte for byte; unknown keys and other
format versions are refused in words.

``fixtures/trained_model_format1.json`` was written by the hand-written ``to_dict`` of commit
c606659 (before the typed forms): ``synthetic_study(n_subjects=3, raters=1, seed=7)``,
``train_model(ds, Hyperparameters(), threads=1)``, ``train_forward(ds, model, members=1,
seed=3)`` (``meta.trained_at``/``seconds`` fixed), with the recommendations of the paper law and
of the forward strategy for row 5 of that study, as that code made them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gaitloop.core.control import StepContext
from gaitloop.core.forward import ForwardBundle, ForwardConfig, ForwardRecommender
from gaitloop.core.forward.ipg import IpgModel
from gaitloop.core.hyperparameters import Hyperparameters
from gaitloop.core.model import FORMAT_VERSION, STORED_MODEL, TrainedModel
from gaitloop.core.reward import RewardModel
from gaitloop.core.scaling import Scaler
from gaitloop.core.stored import StoredFormatError

FIXTURE = Path(__file__).parent / "fixtures" / "trained_model_format1.json"


@pytest.fixture(scope="module")
def stored() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(FIXTURE.read_text())
    return data


def _arrays(obj: Any, path: str = "") -> list[tuple[str, np.ndarray]]:
    """Every numpy array of a loaded model, by its path in the stored JSON."""
    if isinstance(obj, np.ndarray):
        return [(path, obj)]
    if isinstance(obj, (list, tuple)):
        return [a for i, v in enumerate(obj) for a in _arrays(v, f"{path}.{i}")]
    if hasattr(obj, "__dataclass_fields__"):
        return [a for k in obj.__dataclass_fields__ for a in _arrays(getattr(obj, k), f"{path}.{k}")]
    return []


def _at(d: Any, path: str) -> Any:
    for part in path.strip(".").split("."):
        d = d[int(part)] if isinstance(d, list) else d[part]
    return d


def test_a_model_stored_by_the_old_code_loads_to_identical_arrays(stored) -> None:
    d = stored["model"]
    model = TrainedModel.from_dict(d)
    arrays = _arrays(model)
    assert len(arrays) > 20
    for path, a in arrays:
        want = np.asarray(_at(d, path), dtype=float)
        assert a.dtype == np.float64 and a.shape == want.shape, path
        np.testing.assert_array_equal(a, want, err_msg=path)
    assert model.hyper == Hyperparameters(**d["hyper"])
    assert model.meta == d["meta"] and model.metrics == d["metrics"]
    assert model.forward is not None and model.forward.config == ForwardConfig()
    assert len(model.forward.members) == 1 and model.forward.ipg.body is None


def test_it_writes_back_byte_for_byte(stored) -> None:
    d = stored["model"]
    again = TrainedModel.from_dict(d).to_dict()
    assert again == d
    assert json.dumps(again) == json.dumps(d)
    assert list(again) == list(d)  # the same key order, "format" first
    without = {k: v for k, v in d.items() if k != "forward"}
    assert TrainedModel.from_dict(without).to_dict() == without  # no "forward" key written


def test_it_recommends_exactly_as_the_old_code_did(stored) -> None:
    model = TrainedModel.from_dict(stored["model"])
    features, settings = np.array(stored["features"]), np.array(stored["settings"])
    assert model.recommend(features, settings).to_dict() == stored["paper"]
    ctx = StepContext(features=features, settings=settings)
    assert ForwardRecommender(model).recommend(ctx).to_dict() == stored["forward"]


def test_format_versions(stored) -> None:
    d = stored["model"]
    assert d["format"] == FORMAT_VERSION == 1
    no_format = {k: v for k, v in d.items() if k != "format"}
    assert TrainedModel.from_dict(no_format).to_dict() == d  # read as format 1, as before
    with pytest.raises(StoredFormatError, match="has format 2, this version reads format 1"):
        TrainedModel.from_dict({**d, "format": 2})
    old_bundle = {**d["forward"], "format": 1}
    with pytest.raises(StoredFormatError, match="forward model has format 1, this version reads "
                                                "format 2: retrain"):
        TrainedModel.from_dict({**d, "forward": old_bundle})
    with pytest.raises(StoredFormatError, match="format None"):
        ForwardBundle.from_dict({k: v for k, v in d["forward"].items() if k != "format"})


@pytest.mark.parametrize(("change", "message"), [
    (lambda d: d.update(extra=1), "model: unknown key 'extra'"),
    (lambda d: d["scaler"].update(center=[0.0]), "unknown key 'center' in scaler"),
    (lambda d: d["rewards"][2].update(bias=0.0), "unknown key 'bias' in rewards.2"),
    (lambda d: d["steady_state"].update(alpha=1.0), "unknown key 'alpha' in steady_state"),
    (lambda d: d["hyper"].update(gamma=0.5), "unknown key 'gamma' in hyper"),
    (lambda d: d["forward"]["config"].update(aim="rating"), "unknown key 'aim' in forward.config"),
    (lambda d: d["forward"]["ipg"].update(extra=None), "unknown key 'extra' in forward.ipg"),
    (lambda d: d["forward"]["members"][0]["forward"].update(cross=[]),
     "unknown key 'cross' in forward.members.0.forward"),
    (lambda d: d.pop("steady_state"), "missing key 'steady_state'"),
    (lambda d: d["rewards"].pop(), "at least 4 items"),
    (lambda d: d["rewards"][0].update(W=[1.0, 2.0]), "2-dimensional array.*rewards.0.W"),
    (lambda d: d["scaler"].update(mean="x"), "array of numbers.*scaler.mean"),
    (lambda d: d["hyper"].update(alpha=-1.0), "alpha must be a finite number > 0"),
    (lambda d: d["hyper"].update(levels="3"), "valid integer at hyper.levels"),
    (lambda d: d["forward"]["config"].update(max_steps=[2, 2, 2, 2, 2, 2, 2.5]),
     "forward.config.max_steps.6"),
])
def test_bad_stored_models_are_refused_in_one_line(stored, change, message) -> None:
    d = json.loads(json.dumps(stored["model"]))
    change(d)
    with pytest.raises(StoredFormatError, match=message) as info:
        TrainedModel.from_dict(d)
    assert "\n" not in str(info.value)
    assert isinstance(info.value, ValueError)


def test_parts_round_trip_on_their_own(stored) -> None:
    d = stored["model"]
    assert Scaler.from_dict(d["scaler"]).to_dict() == d["scaler"]
    assert RewardModel.from_dict(d["rewards"][0]).to_dict() == d["rewards"][0]
    assert Hyperparameters.from_dict(d["hyper"]).to_dict() == d["hyper"]
    assert ForwardConfig.from_dict(d["forward"]["config"]).to_dict() == d["forward"]["config"]
    assert ForwardBundle.from_dict(d["forward"]).to_dict() == d["forward"]
    with pytest.raises(StoredFormatError, match="hyperparameters: unknown key 'strategy'"):
        Hyperparameters.from_dict({"strategy": "paper"})


def test_numbers_are_written_as_given_and_nan_as_before() -> None:
    # the hyperparameters column keeps what was asked for (an int stays an int in the JSON)
    assert json.dumps(Hyperparameters(alpha=1, l1_steady=30).to_dict()) == json.dumps(
        {"levels": 3, "l1_quadratic": 1.0, "l1_linear": 1.0, "l1_steady": 30, "alpha": 1,
         "beta": 0.03, "eps": 1e-06})
    rm = RewardModel(np.eye(2) * -1.0, np.zeros(2), np.float64(2.0), levels=np.int64(3))
    out = rm.to_dict()
    assert json.dumps(out) == ('{"W": [[-1.0, -0.0], [-0.0, -1.0]], "w": [0.0, 0.0], "b": 2.0, '
                               '"levels": 3, "objective": NaN, "eps": 1e-06, "meta": {}}')
    back = RewardModel.from_dict(json.loads(json.dumps(out)))
    assert np.isnan(back.objective) and back.levels == 3 and type(back.levels) is int


def test_an_ipg_body_companion_is_stored_only_when_there_is_one() -> None:
    base = IpgModel(np.zeros(3), np.ones(3), np.zeros(2), np.zeros((3, 2)), 1.0)
    assert "body" not in base.to_dict()
    nested = IpgModel(base.mu, base.sd, base.m, base.B, 2.0, body=base)
    back = IpgModel.from_dict(json.loads(json.dumps(nested.to_dict())))
    assert back.body is not None and back.body.body is None and back.l2 == 2.0


def test_the_stored_model_has_a_json_schema() -> None:
    schema = STORED_MODEL.json_schema()
    text = json.dumps(schema)
    assert "steady_state" in text and "additionalProperties" in text
