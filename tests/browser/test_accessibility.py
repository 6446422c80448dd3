"""Accessibility audit (axe-core, WCAG 2.1 A/AA + best practice), keyboard reachability and the
1024×768 tablet layout of the sign-in, therapist and clinician views, and the designed loading /
error states. The researcher's models, evaluation and study views and the admin's users are
audited inside their flows (test_researcher_admin.py, test_study.py), where the tables and
progress bars exist without starting the jobs twice."""

from __future__ import annotations

import re
import uuid

import pytest
from playwright.sync_api import expect

from tests.browser.a11y import (
    MIN_DELTA_E,
    assert_tab_reaches_everything,
    audit,
    audit_both_sizes,
    cvd_delta_e,
    parse_css_rgb,
)
from tests.browser.conftest import rate_with_keys, sign_in

pytestmark = pytest.mark.browser

REC_TIMEOUT = 90_000


def test_signin_and_refused_view(app_server, page) -> None:  # type: ignore[no-untyped-def]
    page.goto(app_server.url + "/")
    expect(page.get_by_role("heading", name="Sign in")).to_be_visible()
    form = {"username": page.get_by_label("Username"), "password": page.get_by_label("Password")}
    audit_both_sizes(page, "sign-in", touch={**form, "sign in": page.get_by_role("button", name="Sign in")},
                shot="signin-tablet")
    # the error state
    page.get_by_label("Username").fill("admin")
    page.get_by_label("Password").fill("wrong-password")
    page.get_by_role("button", name="Sign in").click()
    expect(page.locator("#signin-error")).to_have_text("Wrong username or password.")
    audit(page, "sign-in with an error")
    # a view of another role: the designed error state with a way back
    sign_in(page, app_server, "admin")
    page.goto(app_server.url + "/#/models")
    expect(page.get_by_text("This view is not available to you")).to_be_visible()
    audit(page, "view not available")


def test_therapist_views(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "therapist")
    expect(page.locator(".subject-btn").first).to_be_visible()
    form = page.get_by_role("form", name="New subject")
    audit_both_sizes(page, "therapist: subjects", touch={
        "subject buttons": page.locator(".subject-btn"),
        "register": form.get_by_role("button", name="Register subject")})
    code = f"A11Y-{uuid.uuid4().hex[:6]}"
    form.get_by_label("Code").fill(code)
    for label, value in (("Height (cm)", "168"), ("Weight (kg)", "64"), ("Age (years)", "52")):
        form.get_by_label(label).fill(value)
    form.get_by_label("Record the initial physiological gait (IPG) settings now").check()
    audit(page, "therapist: new subject with the IPG steppers")
    form.get_by_role("button", name="Register subject").click()
    expect(page.get_by_role("heading", name=f"Subject {code}")).to_be_visible()
    audit_both_sizes(page, "therapist: subject", touch={
        "steppers": page.locator(".stepper button:not([disabled])"),
        "start session": page.get_by_role("button", name="Start Table VIII session")})
    page.get_by_role("button", name="Start Table VIII session").click()
    page.wait_for_url(re.compile(r"#/collect/session/\d+$"))

    # a set running: transient, then the rating window with the pads enabled
    page.get_by_role("button", name=re.compile(r"^Start set")).click()
    expect(page.get_by_test_id("timer-phase")).to_contain_text("Transient")
    audit(page, "therapist: transient")
    page.get_by_role("button", name="Skip transient").click()
    expect(page.get_by_test_id("timer-phase")).to_contain_text("Rating window")
    for key in "2wdx":
        page.keyboard.press(key)
    page.get_by_role("button", name="Save ratings").click()
    expect(page.get_by_test_id("save-note")).to_contain_text("Saved set 1")
    # the list is drawn again after the save; wait for it before marking its buttons
    expect(page.get_by_role("button", name="Next set →")).to_be_enabled()
    pads = page.locator(".pad")
    expect(pads).to_have_count(12)
    audit_both_sizes(page, "therapist: session", key={
        "set list": page.get_by_role("list", name="Protocol sets"),
        "timer": page.get_by_test_id("timer-seconds"),
    }, touch={
        "phase pads": pads,
        "set buttons": page.locator(".set-btn"),
        "save": page.get_by_role("button", name="Save ratings"),
        "next set": page.get_by_role("button", name="Next set →"),
        "start/restart set": page.locator(".timer-box button"),
        "walk": page.get_by_role("button", name="Walk on the virtual Lokomat"),
    }, shot="therapist-tablet")
    assert_tab_reaches_everything(page, "therapist: session")


def test_clinician_views(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "clinician")
    expect(page.get_by_role("heading", name="Start a live trial")).to_be_visible()
    expect(page.get_by_label("Subject")).to_be_enabled()
    audit_both_sizes(page, "clinician: start", touch={
        "start": page.get_by_role("button", name="Start trial"),
        "selects": page.locator("form select:visible")})
    page.get_by_label("Subject").select_option(index=0)
    page.get_by_label("Scenario").select_option("2")
    page.get_by_label("Speed (virtual device)").select_option("200")
    page.get_by_role("button", name="Start trial").click()
    page.wait_for_url(re.compile(r"#/trial/\d+$"))
    rate_with_keys(page, "2wdx")  # the default strategy recommends once the walk is rated
    expect(page.get_by_test_id("rec-text")).to_be_visible(timeout=REC_TIMEOUT)
    try:
        answers = page.get_by_role("group", name="Your answer to the recommendation").get_by_role("button")
        expect(answers).to_have_count(3)
        # ✓ / ✗ / ?: never colour alone (symbol and word differ), and colours that stay apart for
        # protanopia, deuteranopia and tritanopia (simulated)
        labels = [t.split() for t in answers.all_inner_texts()]
        assert [x[0] for x in labels] == ["✓", "✗", "?"] and [x[1] for x in labels] == [
            "agree", "disagree", "unsure"], labels
        colours = {a: parse_css_rgb(page.locator(f".answer-{a}").evaluate(
            "(e) => getComputedStyle(e).borderTopColor")) for a in ("agree", "disagree", "unsure")}
        worst = cvd_delta_e(colours)
        assert min(worst.values()) >= MIN_DELTA_E, worst
        audit_both_sizes(page, "clinician: recommendation", key={
            "recommendation": page.get_by_test_id("rec-text"),
            "settings table": page.get_by_test_id("settings-table"),
            "timeline": page.get_by_test_id("timeline-svg"),
        }, touch={
            "✓/✗/?": answers,
            "apply": page.locator("#apply-rec"),
            "physiological": page.get_by_role("button", name="Physiological gait reached"),
            "rating pads": page.locator(".pad"),
            "save ratings": page.get_by_role("button", name="Save ratings"),
        }, shot="clinician-tablet")
        assert_tab_reaches_everything(page, "clinician: live trial")
        # an answer given (pressed) and the editor of a different change opened
        page.get_by_role("button", name="Unsure about the recommendation").click()
        expect(page.get_by_test_id("answer-note")).to_contain_text("Logged: ? unsure")
        other = page.get_by_role("button", name="Apply a different change…")
        if other.is_enabled():
            other.click()
            expect(page.locator("#other-change")).to_be_visible()
        audit_both_sizes(page, "clinician: answered, different change", touch={
            "steppers": page.locator("#other-change .stepper button:not([disabled])")}
            if other.is_enabled() else None)
    finally:  # a running trial keeps its virtual device busy: finish it
        page.get_by_role("button", name="Finish trial").click()
        page.get_by_role("button", name="Confirm: finish trial").click()
        expect(page.get_by_test_id("live-pill")).to_have_text("finished")
    audit(page, "clinician: finished trial")


def test_loading_error_and_empty_states(app_server, page) -> None:  # type: ignore[no-untyped-def]
    """The designed states are shown (not a blank card), audited, and lead somewhere."""
    sign_in(page, app_server, "admin")
    expect(page.get_by_test_id("users-table")).to_be_visible()
    # loading: the real server's answer held back until the state has been checked
    held = []
    page.route("**/api/v1/users", held.append)
    page.reload()
    loading = page.locator(".state-loading", has_text="Loading users…")
    expect(loading).to_have_attribute("role", "status")
    audit(page, "admin: loading state")
    assert held, "the users request was not made"
    for route in held:
        route.continue_()
    page.unroute("**/api/v1/users")
    expect(page.get_by_test_id("users-table")).to_be_visible()

    # error: the network is gone while the view loads (the page itself is loaded, the route
    # #/users/again mounts the view anew); "Try again" recovers once it is back
    page.context.set_offline(True)
    page.evaluate("location.hash = '#/users/again'")
    error = page.locator(".state-error", has_text="Users could not be loaded")
    expect(error).to_have_attribute("role", "alert")
    audit(page, "admin: error state")
    page.context.set_offline(False)
    page.get_by_role("button", name="Try again").click()
    expect(page.get_by_test_id("users-table")).to_be_visible()

    # a trial that does not exist: an error with the way back
    page.get_by_role("button", name="Sign out").click()
    sign_in(page, app_server, "clinician")
    page.goto(app_server.url + "/#/trial/999999")
    expect(page.locator(".state-error", has_text="Trial 999999 could not be opened")).to_be_visible()
    audit(page, "clinician: trial not found")
    page.get_by_role("link", name="Back to trials").click()
    expect(page.get_by_role("heading", name="Start a live trial")).to_be_visible()
