"""The researcher imports a study from the Study view: a zip of manifest.csv and recordings (built
with the API tests' helpers) is uploaded after a confirmation, its job's progress reaches 100 %,
the summary names what was stored and the import is listed; the same zip again changes nothing;
a zip with bad rows is refused with a table of its problems by row and column. The card's
controls fit a 1024×768 tablet, are large enough to touch and pass the accessibility audit."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from playwright.sync_api import expect

from tests.api import study_manifest_helpers as helpers
from tests.browser.a11y import DESKTOP, audit_both_sizes, check_tablet_layout, no_horizontal_scroll
from tests.browser.conftest import eventually, query, sign_in

pytestmark = pytest.mark.browser


def _zip(folder: Path, name: str) -> Path:
    path = folder.parent / name
    path.write_bytes(helpers.zip_folder(folder))
    return path


def _bad_study(tmp_path: Path) -> Path:
    """Row 2 with BWS 85.5 kg (over the device's 85 kg), row 3 with a rating of 4."""
    row = {"subject": "EXT-09", "session": "v1", **helpers.SETTINGS}
    body = {"height_cm": 170, "weight_kg": 70, "age_years": 40}
    rows = [{**row, "bws": 85.5, "recording": "a.csv", **body, **helpers.ratings("T9", (3, 3, 2, 3))},
            {**row, "bws": 20, "recording": "b.csv", **helpers.ratings("T9", (3, 4, 2, 3))}]
    files = {"a.csv": helpers.si_recording(2000), "b.csv": helpers.si_recording(2000)}
    return _zip(helpers.write_study(tmp_path / "bad", rows, files).parent, "bad.zip")


def _finished(page) -> None:  # type: ignore[no-untyped-def]
    """Wait for the import's job to end (done or failed) and its outcome to be shown."""
    expect(page.get_by_test_id("import-job-text")).to_have_text(re.compile(r": (Done|Failed) "),
                                                                timeout=120_000)
    expect(page.get_by_test_id("import-note")).to_have_text("")


def _choose(page, path: Path, raters: str = "") -> None:  # type: ignore[no-untyped-def]
    page.get_by_label("Study zip", exact=True).set_input_files(str(path))
    page.get_by_label("Raters who have accounts (optional)").fill(raters)
    page.get_by_test_id("import-start").click()
    expect(page.get_by_test_id("import-confirm-box")).to_have_text(re.compile(
        rf"Import {re.escape(path.name)} into the study database\? Other users will see its "
        "subjects and ratings."))


def test_researcher_imports_a_study_and_sees_a_refused_one_s_problems(app_server, page, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    good = _zip(helpers.two_subject_study(tmp_path / "ext").parent, "ext.zip")
    sign_in(page, app_server, "researcher")
    page.get_by_role("link", name="Study").click()
    card = page.get_by_test_id("import-card")
    expect(card.get_by_role("heading", name="Import a study")).to_be_visible()
    expect(page.get_by_label("Raters who have accounts (optional)")).to_have_attribute(
        "aria-describedby", re.compile("help"))

    # nothing chosen: an alert, no confirmation
    page.get_by_test_id("import-start").click()
    expect(page.get_by_test_id("import-error")).to_have_text("Choose the study's zip file.")
    expect(page.get_by_test_id("import-confirm-box")).to_be_hidden()

    # a cancelled confirmation uploads nothing
    before = query(app_server, "SELECT count(*) FROM study_imports")[0][0]
    _choose(page, good, "T1=therapist, T2=clinician")
    expect(page.get_by_test_id("import-confirm")).to_be_focused()
    page.get_by_test_id("import-cancel").click()
    expect(page.get_by_test_id("import-confirm-box")).to_be_hidden()
    assert query(app_server, "SELECT count(*) FROM study_imports")[0][0] == before

    _choose(page, good, "T1=therapist, T2=clinician")
    page.get_by_role("button", name="Import", exact=True).click()
    _finished(page)
    expect(page.get_by_test_id("import-error")).to_have_text("")
    bar = page.get_by_test_id("import-progress")
    expect(bar).to_have_attribute("aria-valuenow", "100")
    expect(bar).to_have_attribute("aria-label", "Import progress")
    outcome = page.get_by_test_id("import-outcome")
    expect(outcome).to_have_text("Imported: 2 new subjects, 3 sessions, 5 conditions, 36 ratings.")
    expect(page.get_by_test_id("import-result")).to_contain_text("T1 → therapist, T2 → clinician")
    first_id = query(app_server, "SELECT max(id) FROM study_imports")[0][0]
    listed = page.get_by_test_id("import-table")
    expect(listed.locator("caption")).to_have_text("Earlier imports, newest first")
    expect(listed.locator("tbody tr").first).to_contain_text(f"#{first_id}")
    expect(listed.locator("tbody tr").first).to_contain_text("ext.zip")
    expect(listed.locator("tbody tr").first).to_contain_text("imported")
    stored = eventually(lambda: query(
        app_server, "SELECT u.username, count(*) FROM ratings r JOIN users u ON u.id = r.rater_id "
        "JOIN conditions c ON c.id = r.condition_id JOIN sessions s ON s.id = c.session_id "
        "JOIN subjects j ON j.id = s.subject_id WHERE j.code IN ('EXT-01', 'EXT-02') "
        "GROUP BY u.username ORDER BY u.username"), lambda v: len(v) == 2)
    assert [tuple(r) for r in stored] == [("clinician", 16), ("therapist", 20)]

    # the same zip again: nothing changes
    _choose(page, good, "T1=therapist, T2=clinician")
    page.get_by_test_id("import-confirm").click()
    _finished(page)
    expect(outcome).to_have_text(f"Already imported (import #{first_id}); nothing changed.")
    expect(listed.locator("tbody tr").first).to_contain_text("unchanged")
    expect(listed.locator("tbody tr").nth(1)).to_contain_text(f"#{first_id}")

    # a zip with bad rows: refused, every problem by row and column, nothing stored
    bad = _bad_study(tmp_path)
    _choose(page, bad)
    audit_both_sizes(page, "researcher: study import, confirmation", key={
        "import card heading": card.get_by_role("heading", name="Import a study"),
    }, touch={
        "file": page.get_by_test_id("import-file"),
        "raters": page.get_by_test_id("import-raters"),
        "import": page.get_by_test_id("import-start"),
        "confirm": page.get_by_test_id("import-confirm"),
        "cancel": page.get_by_test_id("import-cancel"),
    })
    page.get_by_test_id("import-confirm").click()
    _finished(page)
    error = page.get_by_test_id("import-error")
    expect(error).to_have_attribute("role", "alert")
    expect(error).to_contain_text("Nothing was imported: 2 problems")
    expect(outcome).to_have_count(0)
    problems = page.get_by_test_id("import-problems")
    expect(problems.locator("caption")).to_have_text("Problems in bad.zip (row 1 is the header)")
    expect(problems.locator("thead th")).to_have_text(["Row", "Column", "Problem"])
    rows = problems.locator("tbody tr")
    expect(rows.locator("th")).to_have_text(["2", "3"])  # by row
    expect(rows.filter(has_text="85.5").locator("th")).to_have_text("2")
    expect(rows.filter(has_text="85.5").locator("td").first).to_have_text("bws")
    expect(rows.filter(has_text="rating.T9.MS").locator("th")).to_have_text("3")
    expect(listed.locator("tbody tr").first).to_contain_text("bad.zip")
    expect(listed.locator("tbody tr").first).to_contain_text("refused")
    assert query(app_server, "SELECT count(*) FROM subjects WHERE code = 'EXT-09'")[0][0] == 0

    audit_both_sizes(page, "researcher: study import, refused", key={
        "problems table": problems, "earlier imports": listed,
    }, touch={
        "file": page.get_by_test_id("import-file"),
        "raters": page.get_by_test_id("import-raters"),
        "import": page.get_by_test_id("import-start"),
    })

    # after a reload: the imports are listed again, and the study tables with the imported raters'
    # agreement (more rater pairs) still fit both sizes
    page.reload()
    page.get_by_test_id("who-role").wait_for()
    expect(page.get_by_test_id("import-table").locator("tbody tr").first).to_contain_text("bad.zip")
    expect(page.get_by_test_id("interrater")).to_contain_text(  # the two seeded raters and the two imported ones
        re.compile(r"(P\d+–P\d+:.*){6}"), timeout=60_000)
    scroll_w, client_w = no_horizontal_scroll(page)
    assert scroll_w <= client_w, f"the study view scrolls sideways at 1280×800: {scroll_w} px"
    check_tablet_layout(page, "researcher: study view after imports", key={
        "inter-rater table": page.get_by_test_id("interrater"),
    }, touch={"import": page.get_by_test_id("import-start")})
    page.set_viewport_size(DESKTOP)
