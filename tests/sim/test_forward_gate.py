"""Round 7 (issue 9, H1/H2): the minimum estimated gap before a step towards the IPG estimate."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import gaitloop.core.forward as forward_mod
from gaitloop.core.forward import ForwardConfig
from gaitloop.core.forward_moves import target_step
from gaitloop.core.settings import (
    SETTING_HI,
    SETTING_KEYS,
    SETTING_LO,
    SETTING_STEPS,
    denormalise,
    normalise,
)
from tests.sim.test_ipg_posterior import _trials

CUR = SETTING_LO + np.round((SETTING_HI - SETTING_LO) / 2 / SETTING_STEPS) * SETTING_STEPS
BWS, SPEED, HIP_ROM, KNEE_OFF = (SETTING_KEYS.index(k) for k in ("bws", "speed", "hip_rom", "knee_offset"))


def _cands() -> list:
    """Every single-setting move of 1–3 grid steps (BWS from 2) from CUR."""
    out = []
    for k in range(7):
        for d in (-1, 1):
            for n in range(2 if k == BWS else 1, 4):
                u = CUR.copy()
                u[k] += d * n * SETTING_STEPS[k]
                out.append((k, d, n, u))
    return out


def _aim(gaps: dict[int, float]) -> np.ndarray:
    """Normalised estimate whose gap from CUR is ``gaps`` (setting index → grid steps)."""
    est = CUR.copy()
    for k, g in gaps.items():
        est[k] += g * SETTING_STEPS[k]
    return normalise(est)


def _step(gaps: dict[int, float], **kw):
    cands = _cands()
    return target_step(_aim(gaps), CUR, ForwardConfig(**kw), cands, np.zeros(len(cands)), None)


def test_the_gate_skips_small_gaps_and_takes_large_ones() -> None:
    gaps = {SPEED: 1.2, HIP_ROM: -0.8}
    assert _step(gaps)[:3] == (SPEED, 1, 1)  # off: the largest gap
    assert _step(gaps, target_min_gap=1.0)[:3] == (SPEED, 1, 1)
    assert _step(gaps, target_min_gap=1.5) is None  # nothing qualifies: the utility path decides
    assert _step({SPEED: 1.6, HIP_ROM: -0.8}, target_min_gap=1.5)[:3] == (SPEED, 1, 2)
    # per setting: speed needs 2 steps, so the next-largest gap is the target
    per = (0.0,) * SPEED + (2.0,) + (0.0,) * (6 - SPEED)
    assert _step(gaps, target_min_gap=per)[:3] == (HIP_ROM, -1, 1)
    # the tolerance still ends the search first
    assert _step({SPEED: 0.4}, target_min_gap=0.0) is None


def test_the_bws_rule() -> None:
    bws_only = (0.0,) * 6 + (1.5,)
    gaps = {BWS: 1.2, KNEE_OFF: 0.9}
    assert _step(gaps)[:3] == (BWS, 1, 2)  # off: a 10 kg move on a 6 kg estimate
    assert _step(gaps, target_min_gap=bws_only)[:3] == (KNEE_OFF, 1, 1)
    assert _step({BWS: -2.0, KNEE_OFF: 0.9}, target_min_gap=bws_only)[:3] == (BWS, -1, 2)
    assert _step({BWS: 1.2}, target_min_gap=bws_only) is None


def test_config_round_trip() -> None:
    assert ForwardConfig().target_min_gap == 0.0
    for g in (0.0, 1.5, (0.0,) * 6 + (1.5,)):
        cfg = ForwardConfig(target_min_gap=g)
        again = ForwardConfig.from_dict(cfg.to_dict())
        assert again == cfg and type(again.target_min_gap) is type(cfg.target_min_gap)
    assert ForwardConfig.from_dict({}).target_min_gap == 0.0  # stored before round 7: off
    assert ForwardConfig.from_dict({"target_min_gap": [1, 1, 1, 1, 1, 1, 2]}).target_min_gap == (
        1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 2.0)


def _reference_target_step(est_norm, current, cfg, cands, gains, mean_norm, strict=None):
    """``target_step`` as it was before round 7 (no gate), to check that off changes nothing."""
    est = np.asarray(est_norm, float)
    w = np.asarray(cfg.target_weight, float)
    gap = (denormalise(est if mean_norm is None else mean_norm + w * (est - mean_norm)) - current) / SETTING_STEPS
    g = dict(zip(map(id, cands), gains, strict=True))
    order = [k for k in np.argsort(-np.abs(gap), kind="stable") if abs(gap[k]) > cfg.target_tol]
    for k in order:
        ok = [c for c in cands if c[0] == k and c[1] == np.sign(gap[k])]
        if cfg.target_veto is not None:
            ok = [c for c in ok if g[id(c)] >= -cfg.target_veto]
        if strict is not None and strict[k]:
            ok = [c for c in ok if c[2] <= abs(gap[k]) + 0.5]
        if ok:
            return min(ok, key=lambda c: (abs(c[2] - abs(gap[k])), c[2]))
    return None


def test_off_by_default_gives_identical_trials(trained, monkeypatch) -> None:
    study, _, model = trained
    cfg = model.forward.config
    assert cfg.target_min_gap == 0.0
    now = _trials(study, model, cfg)
    assert now == _trials(study, model, replace(cfg, target_min_gap=(0.0,) * 7))
    monkeypatch.setattr(forward_mod, "target_step", _reference_target_step)
    assert now == _trials(study, model, cfg)


@pytest.mark.parametrize("gap", [1.5, (0.0,) * 6 + (1.5,)])
def test_a_trial_runs_with_the_gate_on(trained, gap) -> None:
    study, _, model = trained
    for steps in _trials(study, model, replace(model.forward.config, target_min_gap=gap), n=2):
        assert len(steps) >= 1
