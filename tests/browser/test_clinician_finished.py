"""A finished trial in the clinician view: its outcome is fixed, so the *Rate now* pads and *Save
ratings* are closed (they stayed open, and a rating saved then changed the step's sum after the
trial's outcome had been written), and no setting is still marked as recommended."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import expect

from tests.browser.conftest import sign_in

pytestmark = pytest.mark.browser

REC_TIMEOUT = 90_000


def test_a_finished_trial_closes_its_ratings(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "clinician")
    page.get_by_label("Scenario").select_option("1")
    page.get_by_label("Speed (virtual device)").select_option("200")
    page.get_by_label("Strategy").select_option("paper")  # recommends without waiting for ratings
    page.get_by_role("button", name="Start trial").click()
    page.wait_for_url(re.compile(r"#/trial/\d+$"))
    expect(page.get_by_test_id("rec-text")).to_be_visible(timeout=REC_TIMEOUT)
    rate = page.get_by_role("region", name=re.compile(r"^Rate now"))
    pads = rate.get_by_role("radio")
    expect(pads.first).to_be_enabled()
    expect(page.locator("th.mark-target")).to_have_count(1)  # the recommended setting ◀
    for key in "2wsx":  # rated, not saved
        page.keyboard.press(key)
    save = rate.get_by_role("button", name="Save ratings")
    expect(save).to_be_enabled()

    page.get_by_role("button", name="Finish trial").click()
    page.get_by_role("button", name="Confirm: finish trial").click()
    expect(page.get_by_test_id("live-pill")).to_have_text("finished")
    expect(save).to_be_disabled()
    assert pads.count() == 12
    for i in range(12):
        expect(pads.nth(i)).to_be_disabled()
    expect(rate).to_contain_text("The trial is finished; ratings are closed.")
    expect(page.locator("th.mark-target")).to_have_count(0)

    # reopened later (Recent trials → Review): the same
    page.reload()
    expect(page.get_by_role("heading", name="Trial finished")).to_be_visible()
    expect(rate.get_by_role("button", name="Save ratings")).to_be_disabled()
    expect(rate.get_by_role("radio").first).to_be_disabled()
    expect(rate).to_contain_text("ratings are closed")
