"""The recommendation card for the `forward` strategy (docs/recommender.md): it may move a
setting by more than one grid step, and it sends how sure its ensemble is (`confidence`,
`unsure`). The card says how many steps and shows the agreement, "unsure" in words; strategies
without an ensemble (`confidence: null`) show no such line."""

from __future__ import annotations

import pytest

from tests.browser.conftest import MOUNT_REC_CARD, sign_in

pytestmark = pytest.mark.browser

RENDER = """async (recs) => {""" + MOUNT_REC_CARD + """
  const out = [];
  for (const rec of recs) {
    card.update({ state: 'running', current_settings: {}, subject: {},
                  steps: [{ index: 2, recommendation: rec, applied_settings: null }] }, {});
    const dir = card.el.querySelector('.rec-dir');
    const conf = card.el.querySelector('[data-testid="rec-confidence"]');
    out.push({ dir: dir ? dir.textContent : null, conf: conf ? conf.textContent : null,
               unsure: conf ? conf.dataset.unsure : null,
               apply: card.el.querySelector('#apply-rec').textContent,
               text: card.el.textContent });
  }
  card.el.remove();
  return out;
}"""

REWARDS = {"HS": 2.3, "MS": 3.6, "TO": 1.8, "MSW": 1.5}


def _rec(**kw):  # type: ignore[no-untyped-def]
    base = {"stop": False, "reason": "step", "strategy": "forward", "model_version": 1,
            "predicted_rewards": REWARDS, "confidence": None, "unsure": None}
    return {**base, **kw}


def test_forward_card_shows_steps_and_how_sure_the_ensemble_is(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "clinician")
    recs = [
        # what a demo trial with strategy=forward logged: 2.6 → 2.4 km/h is two 0.1 km/h steps
        _rec(setting="speed", direction=-1, **{"from": 2.6, "to": 2.4}, confidence=0.625, unsure=False),
        _rec(setting="knee_rom", direction=-1, **{"from": 62.0, "to": 59.0}, confidence=0.0, unsure=True),
        _rec(setting="knee_rom", direction=1, **{"from": 41.0, "to": 44.0}, strategy="paper"),
        _rec(setting=None, direction=0, stop=True, reason="converged", confidence=0.25, unsure=True),
        _rec(setting=None, direction=0, stop=True, reason="converged", strategy="paper"),
    ]
    shown = page.evaluate(RENDER, recs)
    assert shown[0]["dir"] == "▼ decrease by 2 steps (s5↓)"
    assert shown[0]["conf"] == "63 % of the ensemble agree" and shown[0]["unsure"] == "false"
    assert shown[0]["apply"] == "Apply Treadmill speed 2.4 km/h"
    assert shown[1]["dir"] == "▼ decrease by one step (s3↓)"
    assert shown[1]["unsure"] == "true"
    assert shown[1]["conf"] == ("? A question, not a step: only 0 % of the ensemble agree. Judge it "
                                "yourself — apply it, answer ?, or apply a different change.")
    assert "Try Knee ROM 62° → 59°?" in shown[1]["text"]
    assert shown[2]["dir"] == "▲ increase by one step (s3↑)"
    assert shown[2]["conf"] is None  # the paper's law has no ensemble
    # ... and nothing stands in for the missing line (the DOM printed "null" there)
    assert "null" not in shown[2]["text"] and "null" not in shown[4]["text"]
    assert shown[3]["dir"] is None and shown[3]["unsure"] == "true"  # a stop the ensemble doubts
    assert shown[3]["conf"] == "? Unsure: only 25 % of the ensemble agree to stop. Judge it yourself."
