"""Researcher views: the evaluation job fills Tables III–V with a progress bar that
reaches 100 %; the study view shows Table VII / agreement / inter-rater agreement from the
server, its downloads work (data package zip, JSON, HTML report), and replay runs."""

from __future__ import annotations

import io
import zipfile

import pytest
from playwright.sync_api import expect

from tests.browser.a11y import audit, audit_both_sizes
from tests.browser.conftest import screenshot, sign_in

pytestmark = pytest.mark.browser


def test_evaluation_job_fills_tables_iii_to_v(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "researcher")
    page.get_by_role("link", name="Evaluation").click()
    page.get_by_label("Splits K").fill("2")
    page.get_by_label("Rating scales").select_option("2")
    page.get_by_test_id("eval-run").click()
    bar = page.get_by_test_id("job-progress")
    expect(bar).to_have_attribute("aria-valuenow", "100", timeout=150_000)
    expect(page.get_by_test_id("table-iii-2")).to_contain_text("Heel strike")
    expect(page.get_by_test_id("table-iv")).to_contain_text("Knee ROM")  # /meta's label
    expect(page.get_by_test_id("table-v-2")).to_contain_text("Overall accuracy")
    expect(page.get_by_test_id("eval-summary")).to_contain_text("2 random 80/20 splits")
    screenshot(page, "researcher-evaluation-results")
    audit_both_sizes(page, "researcher: evaluation results", key={
        "progress bar": bar, "Table III": page.get_by_test_id("table-iii-2"),
        "Table IV": page.get_by_test_id("table-iv"), "Table V": page.get_by_test_id("table-v-2"),
    }, touch={
        "run": page.get_by_test_id("eval-run"),
        "fields": page.get_by_role("form", name="Evaluation").locator("input, select"),
    }, shot="researcher-evaluation-tablet")


def test_study_view_tables_downloads_and_replay(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "researcher")
    page.get_by_role("link", name="Study").click()
    expect(page.get_by_role("heading", name="Study: Table VII and agreement")).to_be_visible()
    expect(page.get_by_test_id("table-vii").or_(page.get_by_text("No finished trials yet"))).to_be_visible()
    # the seeded study has two virtual therapists rating every condition
    ir = page.get_by_test_id("interrater")
    expect(ir).to_be_visible(timeout=60_000)
    expect(ir).to_contain_text("All phases")
    screenshot(page, "researcher-study-tables")
    audit_both_sizes(page, "researcher: study tables", key={
        "inter-rater table": ir,
    }, touch={
        "filter": page.get_by_role("button", name="Apply filter"),
        "downloads": page.locator('[data-testid^="download-"]'),
        "replay": page.get_by_test_id("replay-run"),
    }, shot="researcher-study-tablet")
    href = page.get_by_test_id("download-zip").get_attribute("href")
    res = page.request.get(app_server.url + href)
    assert res.status == 200 and res.headers["content-type"] == "application/zip"
    names = zipfile.ZipFile(io.BytesIO(res.body())).namelist()
    assert "datapackage.json" in names and "trial_steps.csv" in names
    report = page.request.get(app_server.url + page.get_by_test_id("download-report")
                              .get_attribute("href"))
    assert report.status == 200 and "Table VII" in report.text()
    page.get_by_label("Sessions").select_option("data_collection")
    page.get_by_role("button", name="Apply filter").click()
    expect(page.get_by_text("No finished trials yet")).to_be_visible()
    assert "kind=data_collection" in page.get_by_test_id("download-json").get_attribute("href")
    page.get_by_test_id("replay-run").click()
    expect(page.get_by_test_id("study-replay")).to_contain_text(
        "No logged steps with a measurement to replay")
    audit(page, "researcher: study, empty filter result and replay")
