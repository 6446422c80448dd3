"""The live-trial view keeps the server's trial state: every connection of its stream starts with
the `state` snapshot (no Last-Event-ID), trivial events are applied by trial.js, and an event it
cannot apply makes it start over from a fresh snapshot instead of merging by hand."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import expect

from tests.browser.conftest import rate_with_keys, sign_in

pytestmark = pytest.mark.browser

REC_TIMEOUT = 90_000


def test_trial_events_are_applied_or_refused(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "clinician")
    out = page.evaluate("""async () => {
        const { applyEvent } = await import('/js/trial.js');
        const trial = { id: 1, state: 'running', current_settings: { a: 1 },
                        steps: [{ index: 0, measured: true, recommendation: { setting: 'a' } }] };
        return {
            answer: applyEvent(trial, 'response_logged', { step: 0, answer: 'agree', reason: null, by: 'c' }),
            unknownStep: applyEvent(trial, 'ratings_logged', { step: 3, sum: 9 }),
            unknownKind: applyEvent(trial, 'something_new', { step: 0 }),
            applied: applyEvent(trial, 'settings_applied',
                                { step: 0, next_step: 1, settings: { a: 2 }, changes: {}, source: 'recommendation' }),
            skipped: applyEvent(trial, 'settings_applied',
                                { step: 4, next_step: 5, settings: { a: 3 }, changes: {}, source: 'recommendation' }),
            told: applyEvent(trial, 'recording_failed', { step: 0, reason: 'disk' }) === trial,
            untouched: trial.steps.length === 1 && trial.steps[0].response === undefined,
        };
    }""")
    assert out["answer"]["steps"][0]["response"] == "agree"
    assert out["unknownStep"] is None and out["unknownKind"] is None and out["skipped"] is None
    assert [s["index"] for s in out["applied"]["steps"]] == [0, 1]
    assert out["applied"]["current_settings"] == {"a": 2}
    assert out["told"] and out["untouched"]


def test_a_gap_is_read_again_from_the_server(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "clinician")
    page.get_by_label("Subject").select_option(index=0)
    page.get_by_label("Scenario").select_option("1")
    page.get_by_label("Speed (virtual device)").select_option("200")
    page.get_by_role("button", name="Start trial").click()
    page.wait_for_url(re.compile(r"#/trial/\d+$"))
    trial_id = int(page.url.rsplit("/", 1)[1])
    connects: list[str | None] = []
    page.on("request", lambda r: connects.append(r.headers.get("last-event-id"))
            if r.url.endswith(f"/trials/{trial_id}/events") else None)
    rate_with_keys(page, "2wdx")
    expect(page.get_by_test_id("rec-text")).to_be_visible(timeout=REC_TIMEOUT)
    expect(page.get_by_test_id("live-pill")).to_have_text("live")

    # the stream is down while the answer is logged elsewhere: the view does not get the event
    page.route(re.compile(r".*/trials/\d+/events$"), lambda route: route.abort())
    page.evaluate("window.gaitloop.trialStream.lose()")
    expect(page.get_by_test_id("live-pill")).to_have_text("reconnecting")
    status = page.evaluate("""async (id) => {
        const csrf = document.cookie.match(/gaitloop_csrf=([^;]*)/)[1];
        const res = await fetch(`/api/v1/trials/${id}/steps/0/response`, { method: 'POST',
            headers: { 'Content-Type': 'application/json', 'X-CSRF-Token': decodeURIComponent(csrf) },
            body: JSON.stringify({ answer: 'unsure', reason: 'from another tablet', client_id: 'other-1' }) });
        return res.status;
    }""", trial_id)
    assert status in (200, 201)
    expect(page.get_by_test_id("answer-note")).not_to_contain_text("unsure")
    # back: the new connection starts from the server's state, not from the last event id
    page.unroute(re.compile(r".*/trials/\d+/events$"))
    page.evaluate("window.gaitloop.trialStream.open()")
    expect(page.get_by_test_id("answer-note")).to_contain_text("Logged: ? unsure", timeout=20_000)
    expect(page.get_by_test_id("live-pill")).to_have_text("live")
    assert connects and all(h is None for h in connects), connects

    # an event the view cannot apply (a step it does not have): it starts over, quietly
    before = len(connects)
    page.evaluate("""() => window.gaitloop.trialStream.onEvent(
        'ratings_logged', { step: 999, ratings: {}, sum: 12 }, '')""")
    expect(page.get_by_test_id("live-pill")).to_have_text("live")
    page.wait_for_timeout(500)
    assert len(connects) == before + 1 and connects[-1] is None
    assert page.locator('.tl-point[data-step="999"]').count() == 0
    expect(page.get_by_test_id("answer-note")).to_contain_text("Logged: ? unsure")
    expect(page.locator("#conn-banner")).to_be_hidden()
