"""ForwardConfig is validated when constructed; stored bundles refuse unknown keys and formats."""

from __future__ import annotations

import json

import pytest

from gaitloop.core.forward import BUNDLE_FORMAT, ForwardBundle, ForwardConfig
from gaitloop.core.model import TrainedModel


@pytest.mark.parametrize(("kw", "field"), [
    ({"max_steps": (2, 2, 2)}, "max_steps"),
    ({"max_steps": [2] * 7}, "max_steps"),
    ({"min_steps": (1, 1, 1, 1, 1, 1, 0)}, "min_steps"),
    ({"min_steps": (3,) * 7}, "min_steps"),
    ({"max_steps": (2, 2, 2, 2, 2, 2, 2.5)}, "max_steps"),
    ({"unsure_below": 1.5}, "unsure_below"),
    ({"cap": -0.1}, "cap"),
    ({"posterior_sd": 0.0}, "posterior_sd"),
    ({"l2": float("nan")}, "l2"),
    ({"margin": "0.1"}, "margin"),
    ({"ipg_pool": -1}, "ipg_pool"),
    ({"ipg_pool": 1.5}, "ipg_pool"),
    ({"patience": 0}, "patience"),
    ({"patience": True}, "patience"),
])
def test_bad_values_are_refused_naming_the_field(kw, field) -> None:
    with pytest.raises(ValueError, match=field):
        ForwardConfig(**kw)


def test_the_defaults_are_valid_and_round_trip() -> None:
    cfg = ForwardConfig()
    assert ForwardConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    assert ForwardConfig(patience=None).patience is None and ForwardConfig(patience=4).patience == 4


def test_unknown_configuration_keys_are_refused() -> None:
    with pytest.raises(ValueError, match="'revert_drop'"):
        ForwardConfig.from_dict({"revert_drop": 2})


def test_stored_bundles_refuse_unknown_keys_and_other_formats(trained) -> None:
    _, _, model = trained
    d = json.loads(json.dumps(model.forward.to_dict()))
    assert d["format"] == BUNDLE_FORMAT
    assert ForwardBundle.from_dict(d).config == model.forward.config
    with pytest.raises(ValueError, match="'cross'"):
        ForwardBundle.from_dict({**d, "cross": {}})
    with pytest.raises(ValueError, match="'bias'"):
        ForwardBundle.from_dict({**d, "members": [{**d["members"][0], "bias": 1}]})
    with pytest.raises(ValueError, match="'aim'"):
        ForwardBundle.from_dict({**d, "config": {**d["config"], "aim": "rating"}})
    old = dict(d)
    del old["format"]
    with pytest.raises(ValueError, match="retrain"):
        ForwardBundle.from_dict(old)
    with pytest.raises(ValueError, match="retrain"):
        ForwardBundle.from_dict({**d, "format": 1})
    whole = json.loads(json.dumps(model.to_dict()))
    whole["forward"] = old
    with pytest.raises(ValueError, match="retrain"):
        TrainedModel.from_dict(whole)
