"""The clinician's start form says what a trial will start from: on the robot adapter (own settings
only) the line under the form no longer repeats the Table VI scenario's heuristic, and the
steppers' note says whether they hold the subject's IPG or, without one, the middle of each range."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import expect

from tests.browser.conftest import sign_in

pytestmark = pytest.mark.browser


def test_the_start_form_says_what_the_trial_starts_from(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "clinician")
    form = page.get_by_role("form", name="Start a live trial")
    expect(form).to_contain_text("Therapists' heuristic (Table VI)")  # scenario on the virtual device
    form.get_by_label("Device", exact=True).select_option("external")
    expect(form.get_by_label("Start from")).to_have_value("settings")
    expect(form).not_to_contain_text("Therapists' heuristic")
    expect(form).to_contain_text("Set the robot to these settings")
    expect(page.get_by_test_id("start-values-note")).to_have_text("Starting values: the subject's IPG.")

    # a subject registered without IPG
    form.get_by_role("button", name="New subject…").click()
    new = page.get_by_role("form", name="New subject")
    new.get_by_label("Code").fill("BR-09")
    new.get_by_label("Height (cm)").fill("172")
    new.get_by_label("Weight (kg)").fill("71")
    new.get_by_label("Age (years)").fill("47")
    new.get_by_role("button", name="Register subject").click()
    expect(form.get_by_label("Subject")).to_have_value(re.compile(r"\d+"))
    form.get_by_label("Start from").select_option("settings")
    expect(page.get_by_test_id("start-values-note")).to_have_text(
        "Starting values: the middle of each device range (this subject's IPG is not recorded).")
