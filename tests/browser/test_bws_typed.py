"""Body-weight support is continuous (Table I): its stepper can be typed to 0.1 kg and steps by 1 kg;
the value the form shows is the value stored."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import expect

from tests.browser.conftest import sign_in

pytestmark = pytest.mark.browser


def test_bws_is_typed_to_0_1_kg_and_stepped_by_1_kg(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "clinician")
    form = page.get_by_role("form", name="Start a live trial")
    form.get_by_role("button", name="New subject…").click()
    new = page.get_by_role("form", name="New subject")
    new.get_by_label("Code").fill("BR-27")
    new.get_by_label("Height (cm)").fill("168")
    new.get_by_label("Weight (kg)").fill("64")
    new.get_by_label("Age (years)").fill("52")
    new.get_by_label("Record the initial physiological gait (IPG) settings now").check()
    bws = new.get_by_label("Body-weight support (kg)")
    bws.fill("27.34")
    bws.press("Tab")
    expect(bws).to_have_value("27.3")  # the nearest device value
    new.get_by_role("button", name="Increase Body-weight support by 1.0 kg").click()
    expect(bws).to_have_value("28.3")
    bws.fill("90")
    bws.press("Tab")
    expect(bws).to_have_value("85")  # the device range ends at 85 kg
    bws.fill("28.3")
    bws.press("Tab")
    new.get_by_role("button", name="Register subject").click()
    expect(form.get_by_label("Subject")).to_have_value(re.compile(r"\d+"))
    subjects = page.evaluate("fetch('/api/v1/subjects').then((r) => r.json())")
    stored = next(s for s in subjects if s["code"] == "BR-27")
    assert stored["physiological_settings"]["bws"] == 28.3
