"""Clinician: an accelerated virtual trial in the browser — pushed recommendation, ✓ stored,
timeline point, apply, a lost connection that recovers without losing or doubling an answer."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import expect

from tests.browser.conftest import (
    MOUNT_REC_CARD,
    eventually,
    query,
    rate_with_keys,
    screenshot,
    sign_in,
)

pytestmark = pytest.mark.browser

REC_TIMEOUT = 90_000  # a measurement is 45 s of device time: well under a second at 200×


def _responses(server, trial_id: int):  # type: ignore[no-untyped-def]
    return query(server, 'SELECT "index", response, response_client_id FROM trial_steps '
                         'WHERE trial_id = :t ORDER BY "index"', t=trial_id)


def _audited_responses(server, trial_id: int) -> int:  # type: ignore[no-untyped-def]
    return query(server, "SELECT count(*) FROM audit a JOIN trial_steps s ON s.id = "
                         "CAST(a.entity_id AS INTEGER) WHERE a.action = 'trial.response' "
                         "AND s.trial_id = :t", t=trial_id)[0][0]


def test_live_trial_recommendation_agree_timeline_and_reconnect(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "clinician")
    expect(page.get_by_role("heading", name="Start a live trial")).to_be_visible()
    page.get_by_label("Subject").select_option(index=0)
    page.get_by_label("Scenario").select_option("1")
    page.get_by_label("Speed (virtual device)").select_option("200")
    screenshot(page, "clinician-start")
    page.get_by_role("button", name="Start trial").click()
    page.wait_for_url(re.compile(r"#/trial/\d+$"))
    trial_id = int(page.url.rsplit("/", 1)[1])

    # the default strategy (forward) recommends once the walk is rated: rate step 0 with the
    # keyboard pads while it walks (2+2+3+2 = 9, a point on the timeline)
    rate_with_keys(page, "2wdx")
    expect(page.locator('.tl-point[data-step="0"]')).to_have_attribute("data-sum", "9")
    # the recommendation is pushed (no reload) and marked in the settings table
    rec = page.get_by_test_id("rec-text")
    expect(rec).to_have_text(re.compile(r"^\S.* → .*|^Stop: .+$"),
                             timeout=REC_TIMEOUT)
    expect(page.get_by_test_id("live-pill")).to_have_text("live")
    # the 3D viewer of this trial is embedded (its URL comes from GET /trials/{id}/viewer)
    frame = page.locator("#viewer-3d iframe.viewer-frame")
    expect(frame).to_have_count(1)
    assert f"%2Ftrial%2F{trial_id}" in (frame.get_attribute("src") or "")
    # the viewer (another port) admits this browser by its sign-in and shows this trial (viser
    # handles its messages in animation frames, which Chromium does not run off screen)
    frame.scroll_into_view_if_needed()
    content = frame.element_handle().content_frame()
    assert content is not None
    content.wait_for_function(
        f"() => document.body.innerText.includes('Trial {trial_id} ·')"
        " && !document.body.innerText.includes('sign in to gaitloop')",
        timeout=30_000, polling=500)
    page.evaluate("window.scrollTo(0, 0)")  # off screen again: no software-WebGL frames
    stranger = page.context.browser.new_context()  # no sign-in: the same URL shows nothing
    try:
        other = stranger.new_page()
        other.goto(frame.get_attribute("src") or "")
        other.wait_for_function(
            "() => document.body.innerText.includes('sign in to gaitloop in this browser')",
            timeout=30_000, polling=500)
        assert "Trial " not in other.inner_text("body")
    finally:
        stranger.close()
    page.get_by_label("Reason for your answer (optional)").fill("as the heuristic says")
    page.get_by_role("button", name="Agree with the recommendation", exact=True).click()
    expect(page.get_by_test_id("answer-note")).to_contain_text("Logged: ✓ agree")
    rows = eventually(lambda: _responses(app_server, trial_id), lambda r: r[0][1] == "agree")
    assert rows[0][1] == "agree"
    expect(page.locator('.tl-answer[data-step="0"][data-answer="agree"]')).to_have_count(1)

    screenshot(page, "clinician-recommendation")

    stop = rec.inner_text().startswith("Stop")
    if not stop:
        page.locator("#apply-rec").click()
        expect(page.get_by_role("heading", name="Recommendation (step 1)")).to_be_visible()
        expect(page.locator('.tl-change[data-step="0"]')).to_have_text(re.compile(r"^s\d[↑↓]"))
        # not rated yet: once measured, the card says it waits for this walk's ratings
        expect(page.get_by_test_id("awaiting-ratings")).to_be_visible(timeout=REC_TIMEOUT)
        screenshot(page, "clinician-awaiting-ratings")
        rate_with_keys(page, "2wdx")
        expect(page.get_by_test_id("rec-text")).to_be_visible(timeout=REC_TIMEOUT)
        step = 1
    else:
        step = 0

    # offline: the banner appears, an answer given meanwhile is kept, sent once when back
    page.context.set_offline(True)
    banner = page.locator("#conn-banner")
    expect(banner).to_be_visible()
    expect(banner).to_contain_text("Connection lost")
    page.get_by_role("button", name="Disagree with the recommendation", exact=True).click()
    expect(page.get_by_test_id("answer-note")).to_contain_text("Not sent yet")
    screenshot(page, "clinician-connection-lost")
    page.context.set_offline(False)
    expect(banner).to_be_hidden(timeout=20_000)
    expect(page.get_by_test_id("answer-note")).to_contain_text("Logged: ✗ disagree", timeout=20_000)
    rows = eventually(lambda: _responses(app_server, trial_id), lambda r: r[step][1] == "disagree")
    assert rows[step][1] == "disagree"
    expect(page.get_by_test_id("live-pill")).to_have_text("live")

    # the stream dropped by the page itself: banner, then recovery by Last-Event-ID
    page.evaluate("window.gaitloop.trialStream.lose()")
    expect(banner).to_be_visible()
    expect(banner).to_be_hidden(timeout=20_000)
    # step 0 ✓, then ✗ (on step 1, or replacing step 0's ✓): two answers logged, none twice
    assert _audited_responses(app_server, trial_id) == 2

    # the therapist's judgement (square) and finishing the trial
    page.get_by_role("button", name="Physiological gait reached").click()
    expect(page.locator(f'.tl-square[data-step="{step}"]')).to_have_count(1)
    finish = page.get_by_role("button", name="Finish trial")
    finish.click()
    page.get_by_role("button", name="Confirm: finish trial").click()
    expect(page.get_by_test_id("live-pill")).to_have_text("finished")
    state = eventually(lambda: query(app_server, "SELECT state FROM trials WHERE id = :t", t=trial_id),
                       lambda r: r[0][0] == "finished")
    assert state[0][0] == "finished"
    page.locator(".timeline-card").scroll_into_view_if_needed()
    screenshot(page, "clinician-timeline")
    # the 1024×768 tablet layout and the accessibility audit: test_accessibility.py


def test_a_stop_says_why_the_strategy_stopped(app_server, page) -> None:  # type: ignore[no-untyped-def]
    """The card's stop text is the stop reason's words from /meta (core.protocol.STOP_REASONS):
    only a converged stop claims a physiological gait."""
    from gaitloop.core.protocol import STOP_REASONS

    sign_in(page, app_server, "clinician")
    shown = page.evaluate("""async () => {""" + MOUNT_REC_CARD + """
      const out = {};
      for (const reason of ['converged', 'rated_physiological', 'no_improvement', 'blocked', undefined]) {
        const rec = { stop: true, setting: null, reason, strategy: 'forward', model_version: 1,
                      predicted_rewards: { HS: 0.1, MS: 0.2, TO: 0.3, MSW: 0.4 } };
        card.update({ state: 'running', current_settings: {}, subject: {},
                      steps: [{ index: 3, recommendation: rec }] }, {});
        const text = card.el.querySelector('[data-testid="rec-text"]');
        out[String(reason)] = [text.textContent, text.dataset.reason];
      }
      card.el.remove();
      return out;
    }""")
    assert shown == {
        **{code: [words[0], code] for code, words in STOP_REASONS.items()},
        "undefined": [STOP_REASONS["converged"][0], "converged"],  # records before `reason`
    }
    assert shown["no_improvement"][0] == "Stop: no further improvement expected"


def test_unsure_is_a_question_and_a_wait_for_ratings_is_said(app_server, page) -> None:  # type: ignore[no-untyped-def]
    """A proposal the ensemble does not back reads as a question; a measured walk whose strategy
    waits for the ratings says so and offers, after a confirming second click, to ask without."""
    sign_in(page, app_server, "clinician")
    shown = page.evaluate("""async () => {""" + MOUNT_REC_CARD.replace(
        "onPhysiological: noop", "onPhysiological: noop, onRecommendUnrated: (i) => { asked.push(i); }").replace(
        "const noop", "const asked = []; const noop") + """
      const rec = (unsure) => ({ stop: false, setting: 'knee_rom', direction: 1, from: 41, to: 44,
        strategy: 'forward', model_version: 1, confidence: unsure ? 0.38 : 0.88, unsure,
        with_ratings: unsure ? false : true, predicted_rewards: { HS: 0.1, MS: 0.2, TO: 0.3, MSW: 0.4 } });
      const out = {};
      for (const unsure of [true, false]) {
        card.update({ state: 'running', current_settings: {}, subject: {}, strategy: 'forward',
                      steps: [{ index: 2, measured: true, recommendation: rec(unsure) }] }, {});
        out[String(unsure)] = {
          text: card.el.querySelector('[data-testid="rec-text"]').textContent,
          confidence: card.el.querySelector('[data-testid="rec-confidence"]').textContent,
          unrated: Boolean(card.el.querySelector('[data-testid="rec-unrated"]')) };
      }
      card.update({ state: 'running', current_settings: {}, subject: {}, strategy: 'forward',
                    steps: [{ index: 4, measured: true, recommendation: null }] }, {});
      out.waiting = card.el.querySelector('[data-testid="awaiting-ratings"]').textContent;
      const ask = card.el.querySelector('[data-testid="recommend-unrated"]');
      ask.click();
      out.afterOne = [...asked];
      ask.click();
      out.afterTwo = [...asked];
      card.el.remove();
      return out;
    }""")
    assert shown["true"]["text"] == "Try Knee ROM 41° → 44°?"
    assert "A question, not a step: only 38 % of the ensemble agree" in shown["true"]["confidence"]
    assert shown["true"]["unrated"] is True
    assert shown["false"] == {"text": "Knee ROM 41° → 44°", "confidence": "88 % of the ensemble agree",
                              "unrated": False}
    assert "Waiting for this walk's ratings" in shown["waiting"]
    assert shown["afterOne"] == [] and shown["afterTwo"] == [4]  # the second click confirms


def test_the_3d_view_does_not_take_the_rating_keys(app_server, page) -> None:  # type: ignore[no-untyped-def]
    """Focus that moves into the embedded viewer without the user (its page focusing itself)
    goes back to the trial page, so the pads' keys keep rating."""
    sign_in(page, app_server, "clinician")
    page.get_by_label("Strategy").select_option("paper")
    page.get_by_role("button", name="Start trial").click()
    page.wait_for_url(re.compile(r"#/trial/\d+$"))
    frame = page.locator("#viewer-3d iframe.viewer-frame")
    expect(frame).to_have_count(1)
    page.mouse.move(5, 5)  # the pointer is not over the viewer
    page.locator("body").click(position={"x": 5, "y": 300})
    page.evaluate("() => document.querySelector('#viewer-3d iframe').contentWindow.focus()")
    page.wait_for_function("() => document.activeElement?.tagName !== 'IFRAME'", timeout=5_000)
    page.keyboard.press("2")  # HS 2
    expect(page.locator(".pad[aria-checked='true']")).to_have_count(1)
    page.get_by_role("button", name="Finish trial").click()
    page.get_by_role("button", name="Confirm: finish trial").click()
