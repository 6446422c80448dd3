"""The forward strategy from the browser (docs/recommender.md): the clinician can choose it for a
trial (the API always accepted it, the start form did not offer it), a version without its model
is explained in words, and a researcher's retrain can fit it (a retrain from the form used to drop
it, so forward trials failed once that version was active). Checkboxes stay beside their words."""

from __future__ import annotations

import json
import re

import pytest
from playwright.sync_api import expect

from tests.browser.conftest import query, sign_in

pytestmark = pytest.mark.browser

REC_TIMEOUT = 90_000


def test_clinician_starts_a_forward_trial_and_sees_its_agreement(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "clinician")
    page.get_by_label("Strategy").select_option(label="forward sensitivity (recommended)")
    page.get_by_label("Scenario").select_option("1")
    page.get_by_label("Speed (virtual device)").select_option("200")
    page.get_by_role("button", name="Start trial").click()
    page.wait_for_url(re.compile(r"#/trial/\d+$"))
    trial_id = int(page.url.rsplit("/", 1)[1])
    assert query(app_server, "SELECT strategy FROM trials WHERE id = :t", t=trial_id)[0][0] == "forward"
    body = page.get_by_test_id("rec-body")
    # nobody rates this walk: the card says the strategy waits, and the clinician asks without
    # the ratings (a second click confirms); the recommendation then says so
    expect(body.get_by_test_id("awaiting-ratings")).to_be_visible(timeout=REC_TIMEOUT)
    ask = body.get_by_test_id("recommend-unrated")
    ask.click()
    expect(ask).to_have_text("Confirm: recommend without the ratings")
    ask.click()
    expect(body.get_by_test_id("rec-text")).to_be_visible(timeout=REC_TIMEOUT)
    expect(body.get_by_test_id("rec-unrated")).to_have_text(
        "Made without this walk's ratings (asked by the clinician).")
    assert query(app_server, "SELECT count(*) FROM audit WHERE action = 'trial.recommend_unrated'"
                 " AND entity_id IN (SELECT CAST(id AS TEXT) FROM trial_steps WHERE trial_id = :t)",
                 t=trial_id)[0][0] == 1
    expect(body).to_contain_text("forward · model v")
    expect(body.get_by_test_id("rec-confidence")).to_contain_text("of the ensemble agree")
    finish = page.get_by_role("button", name="Finish trial")
    finish.click()
    page.get_by_role("button", name="Confirm: finish trial").click()
    expect(page.get_by_test_id("live-pill")).to_have_text("finished")


def test_a_version_without_the_forward_model_is_explained(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "clinician")
    page.route(re.compile(r".*/api/v1/trials$"), lambda route: route.fulfill(
        status=422, content_type="application/json",
        body=json.dumps({"error": {"code": "invalid", "field": "strategy",
                                   "message": "model version 1 has no forward model: choose the "
                                              "paper strategy, or train a version with the "
                                              "forward strategy"}}))
        if route.request.method == "POST" else route.continue_())
    page.get_by_label("Strategy").select_option("forward")
    page.get_by_role("button", name="Start trial").click()
    expect(page.get_by_role("form", name="Start a live trial").get_by_role("alert")).to_have_text(
        "The active model version has no forward model: choose another strategy, "
        "or ask a researcher for a version trained with it.")


def test_retrain_can_fit_the_forward_strategy(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "researcher")
    sent: list[dict] = []

    def capture(route) -> None:  # type: ignore[no-untyped-def]
        if route.request.method != "POST":
            return route.continue_()
        sent.append(json.loads(route.request.post_data or "{}"))
        # no real training here: the other tests rely on the model versions they know
        return route.fulfill(status=422, content_type="application/json",
                             body=json.dumps({"error": {"code": "invalid", "message": "not in this test"}}))

    page.route(re.compile(r".*/api/v1/models$"), capture)
    box = page.get_by_label("Also fit the forward strategy (experimental; training takes longer)")
    expect(box).not_to_be_checked()
    strategy = page.locator("#hp-strategy")
    expect(strategy).to_have_value("forward")  # /meta's default strategy, selected
    strategy.select_option("paper")
    page.get_by_role("button", name="Retrain model").click()
    expect(page.get_by_role("form", name="Retrain").get_by_role("alert")).to_contain_text("not in this test")
    box.check()
    page.get_by_role("button", name="Retrain model").click()
    expect(page.get_by_role("form", name="Retrain").get_by_role("alert")).to_contain_text("not in this test")
    assert [b.get("forward") for b in sent] == [None, True]
    assert all(b["strategy"] == "paper" for b in sent)
    assert _beside_its_words(page, "#hp-forward")


def test_the_ipg_checkbox_stays_beside_its_words(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "therapist")
    expect(page.get_by_role("form", name="New subject")).to_be_visible()
    assert _beside_its_words(page, "#with-ipg")


def _beside_its_words(page, selector: str) -> bool:  # type: ignore[no-untyped-def]
    """The checkbox sits left of its label's first line of text, on the same line."""
    return bool(page.evaluate("""(sel) => {
      const box = document.querySelector(sel), label = box.closest('label');
      const text = [...label.childNodes].find((n) => n.nodeType === Node.TEXT_NODE && n.textContent.trim());
      const range = document.createRange(); range.selectNodeContents(text);
      const first = range.getClientRects()[0], b = box.getBoundingClientRect();
      return first.top < b.bottom && b.top < first.bottom && first.left > b.right;
    }""", selector))


def test_version_details_say_whether_the_forward_model_is_fitted(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "researcher")
    page.get_by_role("button", name="Details of v1").click()
    expect(page.get_by_test_id("forward-fitted")).to_have_text(
        "Forward strategy: fitted (clinicians can choose it for a trial).")  # the demo seed fits it


def test_version_details_say_when_the_forward_model_is_missing(app_server, page) -> None:  # type: ignore[no-untyped-def]
    def without_forward(route) -> None:  # type: ignore[no-untyped-def]
        model = route.fetch().json()
        (model.get("parameters") or {}).pop("forward", None)
        route.fulfill(status=200, content_type="application/json", body=json.dumps(model))

    sign_in(page, app_server, "researcher")
    page.route(re.compile(r".*/api/v1/models/\d+$"), without_forward)
    page.get_by_role("button", name="Details of v1").click()
    expect(page.get_by_test_id("forward-fitted")).to_have_text(
        "Forward strategy: not fitted (trials on this version cannot use it).")
