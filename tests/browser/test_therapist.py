"""Therapist: register a subject, start a Table VIII session, rate a set with the pads and the
keyboard; the ratings are stored for the therapist and the next set is highlighted."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import expect

from tests.browser.conftest import eventually, query, screenshot, sign_in

pytestmark = pytest.mark.browser


def test_therapist_rates_a_protocol_set(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "therapist")
    expect(page.get_by_role("heading", name="Choose the subject")).to_be_visible()
    expect(page.locator(".subject-btn").first).to_be_visible()
    screenshot(page, "therapist-subjects")

    form = page.get_by_role("form", name="New subject")
    form.get_by_label("Code").fill("BR-01")
    form.get_by_label("Height (cm)").fill("170")
    form.get_by_label("Weight (kg)").fill("70")
    form.get_by_label("Age (years)").fill("40")
    form.get_by_label("Sex").select_option("female")
    form.get_by_label("Record the initial physiological gait (IPG) settings now").check()
    form.get_by_role("button", name="Register subject").click()
    expect(page.get_by_role("heading", name="Subject BR-01")).to_be_visible()
    expect(page.get_by_text("No sessions yet")).to_be_visible()
    page.get_by_role("button", name="Increase Knee ROM by 3°").first.click()
    screenshot(page, "therapist-subject")
    page.get_by_role("button", name="Start Table VIII session").click()
    page.wait_for_url(re.compile(r"#/collect/session/\d+$"))
    session_id = int(page.url.rsplit("/", 1)[1])

    sets = page.get_by_role("list", name="Protocol sets").locator("li")
    expect(sets).to_have_count(32)
    expect(sets.nth(0)).to_have_attribute("aria-current", "step")
    expect(page.get_by_role("heading", name=re.compile(r"^Set 1 of 32"))).to_be_visible()
    # the virtual patient walks set 1: live joint angles, then the condition's recording
    page.get_by_label("Virtual patient speed").select_option("100")
    page.get_by_role("button", name="Walk on the virtual Lokomat").click()
    expect(page.get_by_test_id("walk-note")).to_contain_text("Virtual patient walking set 1")
    expect(page.locator("#cplot-title ~ * canvas, section:has(#cplot-title) canvas").first
           ).to_be_visible(timeout=20_000)
    recorded = eventually(lambda: query(
        app_server, "SELECT r.source FROM recordings r JOIN conditions c ON c.id = r.condition_id "
        "WHERE c.session_id = :s AND c.protocol_set = 1", s=session_id), bool, timeout_s=60)
    assert [tuple(r) for r in recorded] == [("simulator",)]
    page.get_by_role("button", name="Stop the virtual patient").click()
    page.get_by_role("button", name=re.compile(r"^Start set")).click()
    expect(page.get_by_test_id("timer-phase")).to_contain_text("Transient")
    screenshot(page, "therapist-transient")
    page.get_by_role("button", name="Skip transient").click()
    expect(page.get_by_test_id("timer-phase")).to_contain_text("Rating window")

    # one pad by click, three by keyboard (HS 1 2 3 · MS Q W E · TO A S D · MSW Z X C)
    page.get_by_role("radio", name=re.compile(r"^Heel strike \(HS\): 3")).click()
    page.locator("body").click(position={"x": 5, "y": 700})
    for key in "wdz":
        page.keyboard.press(key)
    expect(page.get_by_role("radio", name=re.compile(r"^Mid-swing \(MSW\): 1"))).to_have_attribute(
        "aria-checked", "true")
    page.keyboard.press("Enter")
    expect(page.get_by_test_id("save-note")).to_contain_text("Saved set 1: HS 3 · MS 2 · TO 3 · MSW 1")
    screenshot(page, "therapist-rated")

    stored = eventually(lambda: query(
        app_server, "SELECT r.phase, r.value, u.username FROM ratings r "
                    "JOIN conditions c ON c.id = r.condition_id JOIN users u ON u.id = r.rater_id "
                    "WHERE c.session_id = :s AND c.protocol_set = 1 ORDER BY r.phase",
        s=session_id), lambda rows: len(rows) == 4)
    assert sorted((p, v) for p, v, _ in stored) == [("HS", 3), ("MS", 2), ("MSW", 1), ("TO", 3)]
    assert {u for *_, u in stored} == {"therapist"}

    page.keyboard.press("n")
    expect(sets.nth(1)).to_have_attribute("aria-current", "step")
    expect(sets.nth(0)).to_contain_text("✓")
    expect(page.get_by_text("1 of 32 sets rated")).to_be_visible()
    expect(page.get_by_text("other raters' ratings stay hidden")).to_be_visible()
    screenshot(page, "therapist-protocol")

    # a set far down the list: the list scrolls so the current set stays visible in it
    page.get_by_role("button", name=re.compile(r"^Set 30:")).click()
    expect(sets.nth(29)).to_have_attribute("aria-current", "step")
    page.get_by_role("button", name=re.compile(r"^Start set")).click()
    page.get_by_role("button", name="Skip transient").click()
    page.locator("body").click(position={"x": 5, "y": 700})
    for key in "3edc":
        page.keyboard.press(key)
    page.keyboard.press("Enter")
    expect(page.get_by_test_id("save-note")).to_contain_text("Saved set 30")
    page.evaluate("() => { document.querySelector('ol.set-list').scrollTop = 0; }")
    page.keyboard.press("n")  # next set: 31, far below the list's scrolled-up view
    expect(sets.nth(30)).to_have_attribute("aria-current", "step")
    inside = page.evaluate("""() => {
      const list = document.querySelector('ol.set-list'), cur = list.querySelector('li[aria-current="step"]');
      const a = list.getBoundingClientRect(), b = cur.getBoundingClientRect();
      return b.top >= a.top - 1 && b.bottom <= a.bottom + 1;
    }""")
    assert inside, "the current set is scrolled out of the set list"
