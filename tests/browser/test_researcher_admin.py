"""Researcher: model versions, retrain with a progress bar that reaches 100 %, activate; the
evaluation and study views' states. Admin: users and roles. Both with the accessibility audit and
the 1024×768 layout checks (tests/browser/a11y.py)."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import expect

from tests.browser.a11y import audit, audit_both_sizes
from tests.browser.conftest import eventually, query, screenshot, sign_in

pytestmark = pytest.mark.browser


def test_researcher_retrains_and_sees_progress_reach_100(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "researcher")
    table = page.get_by_test_id("models-table")
    expect(table.locator('tr[data-version="1"]')).to_contain_text("active")
    page.get_by_role("button", name="Details of v1").click()
    expect(page.get_by_role("heading", name="Hyperparameters")).to_be_visible()
    expect(page.get_by_role("definition").first).to_be_visible()
    screenshot(page, "researcher-models")
    audit(page, "researcher: models with details")

    page.get_by_label("Rating levels S").select_option("2")
    page.locator("#hp-strategy").select_option("paper")  # the fast fit: no forward ensemble
    page.get_by_role("button", name="Retrain model").click()
    bar = page.get_by_test_id("job-progress")
    expect(bar).to_be_visible()
    expect(bar).to_have_attribute("aria-valuenow", "100", timeout=150_000)
    expect(page.get_by_test_id("job-text")).to_contain_text("Done · 100 %")
    new = table.locator('tr[data-version="2"]')
    expect(new).to_be_visible()
    screenshot(page, "researcher-retrain")
    audit_both_sizes(page, "researcher: models after a retrain", key={
        "models table": table, "progress bar": bar, "job text": page.get_by_test_id("job-text"),
    }, touch={
        "retrain": page.get_by_role("button", name="Retrain model"),
        "details/activate": table.get_by_role("button"),
        "hyperparameter fields": page.get_by_role("form", name="Retrain").locator("input, select"),
    }, shot="researcher-models-tablet")
    status = eventually(lambda: query(app_server, "SELECT status FROM models WHERE version = 2"),
                        lambda r: r and r[0][0] == "ready")
    assert status[0][0] == "ready"

    # activate the new version, then the old one again (other tests' trials use the active one)
    # activating changes what every clinician's next trial uses: it asks first
    page.get_by_role("button", name="Activate v2").click()
    page.get_by_role("button", name="Cancel").click()
    assert query(app_server, "SELECT active FROM models WHERE version = 2")[0][0] in (False, 0)
    page.get_by_role("button", name="Activate v2").click()
    page.get_by_role("button", name="Activate v2 now").click()
    expect(new).to_contain_text("active")
    page.get_by_role("button", name="Activate v1").click()
    page.get_by_role("button", name="Activate v1 now").click()
    expect(table.locator('tr[data-version="1"]')).to_contain_text("active")

    page.get_by_role("link", name="Evaluation").click()
    expect(page.get_by_role("heading", name="Evaluation (Tables III–V)")).to_be_visible()
    expect(page.get_by_test_id("eval-run")).to_be_enabled()
    screenshot(page, "researcher-evaluation")
    audit(page, "researcher: evaluation, no results yet")
    page.get_by_role("link", name="Study").click()
    expect(page.get_by_role("heading", name="Study: Table VII and agreement")).to_be_visible()
    expect(page.get_by_test_id("table-vii").or_(page.get_by_text("No finished trials yet"))).to_be_visible()
    screenshot(page, "researcher-study")


def test_admin_creates_a_user_and_changes_the_role(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "admin")
    users = page.get_by_test_id("users-table")
    expect(users.locator('tr[data-username="therapist"]')).to_be_visible()
    form = page.get_by_role("form", name="New user")
    form.get_by_label("Username").fill("nurse-ui")
    form.get_by_label("Display name").fill("Nurse (UI test)")
    form.get_by_label("Role").select_option("therapist")
    form.get_by_label("Initial password").fill("a-long-enough-password-1")
    form.get_by_role("button", name="Create user").click()
    row = users.locator('tr[data-username="nurse-ui"]')
    expect(row).to_be_visible()
    # a role change waits for its confirmation; Cancel puts the select back
    page.get_by_label("Role of nurse-ui").select_option("researcher")
    row.get_by_role("button", name="Cancel").click()
    expect(page.get_by_label("Role of nurse-ui")).to_have_value("therapist")
    assert query(app_server, "SELECT role FROM users WHERE username = 'nurse-ui'")[0][0] == "therapist"
    page.get_by_label("Role of nurse-ui").select_option("clinician")
    expect(row.get_by_text("Change nurse-ui from therapist to clinician?")).to_be_visible()
    row.get_by_role("button", name="Change role").click()
    expect(page.get_by_label("Role of nurse-ui")).to_have_value("clinician")
    expect(page.get_by_label("Role of nurse-ui")).to_be_enabled()
    role = eventually(lambda: query(app_server, "SELECT role FROM users WHERE username = 'nurse-ui'"),
                      lambda r: r and r[0][0] == "clinician")
    assert role[0][0] == "clinician"
    # the way back into an account: a weak password is refused in words, a good one is set
    row = users.locator('tr[data-username="nurse-ui"]')
    before = query(app_server, "SELECT password_hash FROM users WHERE username = 'nurse-ui'")[0][0]
    row.get_by_role("button", name="Reset password…").click()
    reset = row.get_by_role("form", name="Reset the password of nurse-ui")
    reset.get_by_label("New password for nurse-ui").fill("password12")
    reset.get_by_role("button", name="Set password").click()
    expect(reset.get_by_role("alert")).not_to_be_empty()
    reset.get_by_label("New password for nurse-ui").fill("a-new-passphrase-for-the-nurse")
    reset.get_by_role("button", name="Set password").click()
    expect(reset).to_be_hidden()
    eventually(lambda: query(app_server, "SELECT password_hash FROM users WHERE username = 'nurse-ui'"),
               lambda r: r and r[0][0] != before)
    screenshot(page, "admin-users")
    audit_both_sizes(page, "admin: users", key={"user table": users}, touch={
        "role selects": users.locator("select"),
        "active switches": users.get_by_role("switch"),
        "create": form.get_by_role("button", name="Create user"),
        "sign out": page.get_by_role("button", name="Sign out"),
    }, shot="admin-tablet")
    assert re.search("Administrator", page.get_by_test_id("who-role").inner_text())
