"""Therapist on a 1024×768 tablet (issue 21, items 2 and 7): the countdown of the rating window
and all 12 phase pads in one viewport while rating; a reload keeps the set's timer; the
optional sound/vibration cues (a "Cues" toggle, off by default, remembered); toasts never cover
the pads, Next set, the timer or the initial-gait steppers, at 1024×768 and at 1280×800.

Also measured: the clicks a new therapist needs from the sign-in form to the first stored rating
(docs/guide-therapist.md, "On a tablet")."""

from __future__ import annotations

import re
import uuid

import pytest
from playwright.sync_api import expect

from tests.browser.a11y import DESKTOP, TABLET, audit_both_sizes
from tests.browser.conftest import eventually, images_dir, new_table8_session, query, sign_in

pytestmark = pytest.mark.browser

# Every pointer press the page receives (the test's clicks), and what the cues did: vibrations
# asked of navigator.vibrate and beeps started through the Web Audio API.
INSTRUMENT = """
  window.__clicks = 0;
  window.addEventListener('mousedown', (e) => { if (e.isTrusted) window.__clicks += 1; }, true);
  window.__vibrations = [];
  navigator.vibrate = (pattern) => { window.__vibrations.push(pattern); return true; };
  window.__beeps = 0;
  const Ctx = window.AudioContext;
  if (Ctx) {
    const make = Ctx.prototype.createOscillator;
    Ctx.prototype.createOscillator = function () { window.__beeps += 1; return make.call(this); };
  }
"""

# The clicks from the sign-in form to the first stored rating: Sign in, the subject, Start
# Table VIII session, Start set, Skip transient, four pads, Save ratings (the username and the
# password are typed).
FIRST_RATING_CLICKS = 10

BOX = "(el) => { const r = el.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; }"


def _boxes(locator) -> list[list[float]]:  # type: ignore[no-untyped-def]
    return locator.evaluate_all(f"(els) => els.map({BOX})")


def _inside(box: list[float], viewport: dict) -> bool:
    left, top, right, bottom = box
    return (right - left > 0 and bottom - top > 0 and left >= -0.5 and top >= -0.5
            and right <= viewport["width"] + 0.5 and bottom <= viewport["height"] + 0.5)


def _overlap(a: list[float], b: list[float]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _seconds_left(page) -> int:  # type: ignore[no-untyped-def]
    text = page.get_by_test_id("timer-seconds").inner_text()
    m = re.fullmatch(r"(\d+) s", text)
    assert m, f"the timer does not count down: {text!r}"
    return int(m.group(1))


def _show_toasts(page) -> None:  # type: ignore[no-untyped-def]
    """Two toasts as the app shows them (the app's own ui.js module), one long error; the app
    keeps two at a time, so these two replace any earlier one."""
    page.evaluate("""async () => {
      const ui = await import('/js/ui.js');
      ui.toast('Recording of the walk of set 1 stored.', 'ok', 20000);
      ui.toast('Ratings not saved: the server could not be reached; they are kept and sent once the connection is back.', 'error', 20000);
    }""")
    expect(page.locator("#toasts > .toast")).to_have_count(2)
    expect(page.locator("#toasts > .toast").first).to_contain_text("Recording of the walk of set 1")


def _toast_overlaps(page, controls: dict) -> list[str]:  # type: ignore[no-untyped-def]
    toasts = _boxes(page.locator("#toasts > .toast"))
    assert toasts and all(t[2] - t[0] > 0 for t in toasts)
    found = []
    for name, loc in controls.items():
        boxes = _boxes(loc)
        assert boxes, f"{name}: not found"
        for i, box in enumerate(boxes):
            for t in toasts:
                if _overlap(box, t):
                    found.append(f"{name} #{i} {box} under the toast {t}")
    return found


def _rating_controls(page) -> dict:  # type: ignore[no-untyped-def]
    """What the therapist presses while a set runs."""
    return {
        "phase pads": page.locator(".pad"),
        "save": page.get_by_role("button", name="Save ratings"),
        "next set": page.get_by_role("button", name="Next set →"),
        "restart set": page.locator(".timer-box button"),
        "cues": page.get_by_role("checkbox", name="Cues"),
    }


def test_tablet_timer_and_pads_in_one_view_reload_cues_and_toasts(app_server, page) -> None:  # type: ignore[no-untyped-def]
    page.set_viewport_size(TABLET)
    page.add_init_script(INSTRUMENT)
    sign_in(page, app_server, "therapist")
    session_id = new_table8_session(page)  # two clicks: the subject, Start Table VIII session

    # the cues are off until the therapist switches them on
    cues = page.get_by_role("checkbox", name="Cues")
    expect(cues).not_to_be_checked()

    page.get_by_role("button", name=re.compile(r"^Start set")).click()
    scroll_at_start = page.evaluate("window.scrollY")
    page.get_by_role("button", name="Skip transient").click()
    expect(page.get_by_test_id("timer-phase")).to_contain_text("Rating window")

    # timer and all 12 pads (and Save / Next set) inside the 1024×768 viewport together, with
    # no scrolling since the set started
    assert page.evaluate("window.scrollY") == scroll_at_start
    pads = page.locator(".pad")
    expect(pads).to_have_count(12)
    timer_box = _boxes(page.get_by_test_id("timer-seconds"))[0]
    assert _inside(timer_box, TABLET), f"the timer is out of view: {timer_box}"
    outside = [b for b in _boxes(pads) if not _inside(b, TABLET)]
    assert not outside, f"pads out of view with the timer at {timer_box}: {outside}"
    for name in ("Save ratings", "Next set →"):
        box = _boxes(page.get_by_role("button", name=name))[0]
        assert _inside(box, TABLET), f"{name} out of view: {box}"
    # and nothing lies over them (the sticky set card, a toast)
    covered = pads.evaluate_all("""(els) => els.filter((el) => {
      const r = el.getBoundingClientRect();
      const hit = document.elementFromPoint(r.left + r.width / 2, r.top + r.height / 2);
      return !(hit === el || el.contains(hit));
    }).map((el) => el.id)""")
    assert not covered, f"pads covered: {covered}"
    page.evaluate("() => document.activeElement?.blur()")
    page.evaluate("document.querySelectorAll('#toasts > *').forEach((e) => e.remove())")
    # the viewport itself (not the full page): timer and pads in one tablet screen
    page.screenshot(path=str(images_dir() / "therapist-rating-tablet.png"))

    # the first rating: four pads and Save
    for name in (r"^Heel strike \(HS\): 3", r"^Mid-stance \(MS\): 2", r"^Toe off \(TO\): 3",
                 r"^Mid-swing \(MSW\): 2"):
        page.get_by_role("radio", name=re.compile(name)).click()
    page.get_by_role("button", name="Save ratings").click()
    expect(page.get_by_test_id("save-note")).to_contain_text("Saved set 1: HS 3 · MS 2 · TO 3 · MSW 2")
    stored = eventually(lambda: query(
        app_server, "SELECT count(*) FROM ratings r JOIN conditions c ON c.id = r.condition_id "
                    "WHERE c.session_id = :s", s=session_id), lambda r: r[0][0] == 4)
    assert stored[0][0] == 4
    clicks = page.evaluate("window.__clicks")
    print(f"clicks from the sign-in form to the first stored rating: {clicks}")
    assert clicks == FIRST_RATING_CLICKS

    # a reload keeps the set's timer: same set, still in the rating window, the seconds go on
    page.get_by_test_id("timer-seconds").wait_for()
    before = _seconds_left(page)
    page.reload()
    expect(page.get_by_role("heading", name=re.compile(r"^Set 1 of 32"))).to_be_visible()
    expect(page.get_by_test_id("timer-phase")).to_contain_text("Rating window")
    after = _seconds_left(page)
    assert before - 5 <= after <= before, f"the timer was reset by the reload: {before} s → {after} s"
    expect(page.get_by_role("radio", name=re.compile(r"^Heel strike \(HS\): 3"))).to_have_attribute(
        "aria-checked", "true")  # the stored ratings are shown again

    # another tablet (nothing in its browser) resumes the same set's timer from the server
    other = page.context.browser.new_context(viewport={"width": 1024, "height": 768})
    try:
        tablet = other.new_page()
        sign_in(tablet, app_server, "therapist")
        tablet.goto(page.url)
        expect(tablet.get_by_role("heading", name=re.compile(r"^Set 1 of 32"))).to_be_visible()
        expect(tablet.get_by_test_id("timer-phase")).to_contain_text("Rating window")
        elsewhere = _seconds_left(tablet)
        assert after - 10 <= elsewhere <= after, f"another tablet: {after} s here, {elsewhere} s there"
    finally:
        other.close()

    # the cues toggle is remembered across a reload
    cues.check()
    page.reload()
    expect(page.get_by_role("heading", name=re.compile(r"^Set 1 of 32"))).to_be_visible()
    expect(page.get_by_role("checkbox", name="Cues")).to_be_checked()
    assert page.evaluate("window.__vibrations") == []  # a resumed window does not cue again

    # a toast while rating covers no pad, neither Save nor Next set, nor the timer: at both sizes
    expect(page.get_by_test_id("timer-phase")).to_contain_text("Rating window")
    for size in (TABLET, DESKTOP):
        page.set_viewport_size(size)
        page.evaluate("window.scrollTo(0, 0)")
        _show_toasts(page)
        overlaps = _toast_overlaps(page, {**_rating_controls(page), "timer": page.locator(".timer-box"),
                                          "cue toggle": page.locator(".cue-toggle"),
                                          "set list": page.get_by_role("list", name="Protocol sets")})
        assert not overlaps, f"at {size}: " + "; ".join(overlaps)
        page.evaluate("document.querySelectorAll('#toasts > *').forEach((e) => e.remove())")

    # the layout checks of the suite: controls in view, uncovered, 44 px; axe at both sizes
    page.set_viewport_size(DESKTOP)
    audit_both_sizes(page, "therapist: rating on a tablet", key={
        "timer": page.get_by_test_id("timer-seconds"),
        "set list": page.get_by_role("list", name="Protocol sets"),
    }, touch={**_rating_controls(page),
              "walk": page.get_by_role("button", name="Walk on the virtual Lokomat")})


def test_cues_sound_and_vibrate_at_the_start_and_end_of_the_rating_window(app_server, page) -> None:  # type: ignore[no-untyped-def]
    page.set_viewport_size(TABLET)
    page.add_init_script(INSTRUMENT)
    page.clock.install()
    sign_in(page, app_server, "therapist")
    new_table8_session(page)
    page.get_by_role("checkbox", name="Cues").check()
    beeps = page.evaluate("window.__beeps")  # switching them on beeps once, as a sample

    page.get_by_role("button", name=re.compile(r"^Start set")).click()
    expect(page.get_by_test_id("timer-phase")).to_contain_text("Transient")
    assert page.evaluate("window.__vibrations") == []
    page.clock.run_for(16_000)  # the 15 s transient runs out: the window starts
    expect(page.get_by_test_id("timer-phase")).to_contain_text("Rating window")
    assert page.evaluate("window.__vibrations") == [200]
    assert page.evaluate("window.__beeps") == beeps + 1
    page.clock.run_for(61_000)  # the 60 s window ends
    expect(page.get_by_test_id("timer-phase")).to_contain_text("Rating window over")
    assert page.evaluate("window.__vibrations") == [200, [150, 100, 150]]
    assert page.evaluate("window.__beeps") == beeps + 3

    # switched off: no more cues
    page.get_by_role("checkbox", name="Cues").uncheck()
    page.get_by_role("button", name="Restart set").click()
    page.get_by_role("button", name="Skip transient").click()
    expect(page.get_by_test_id("timer-phase")).to_contain_text("Rating window")
    assert page.evaluate("window.__vibrations") == [200, [150, 100, 150]]


def test_toasts_leave_the_initial_gait_steppers_free(app_server, page) -> None:  # type: ignore[no-untyped-def]
    """The subject page's IPG steppers (the toast "Subject … registered" arrives with them)."""
    sign_in(page, app_server, "therapist")
    for size in (TABLET, DESKTOP):
        page.set_viewport_size(size)
        page.goto(app_server.url + "/#/collect")
        expect(page.get_by_role("heading", name="Choose the subject")).to_be_visible()
        expect(page.locator(".subject-btn").first).to_be_visible()
        code = f"TB-{uuid.uuid4().hex[:6].upper()}"
        form = page.get_by_role("form", name="New subject")
        form.get_by_label("Code").fill(code)
        for label, value in (("Height (cm)", "172"), ("Weight (kg)", "71"), ("Age (years)", "45")):
            form.get_by_label(label).fill(value)
        form.get_by_role("button", name="Register subject").click()
        expect(page.get_by_role("heading", name=f"Subject {code}")).to_be_visible()
        expect(page.locator("#toasts > .toast")).to_contain_text(f"Subject {code} registered")
        _show_toasts(page)
        for scroll in ("window.scrollTo(0, 0)", "window.scrollTo(0, document.body.scrollHeight)"):
            page.evaluate(scroll)
            overlaps = _toast_overlaps(page, {"IPG steppers": page.locator(".stepper button, .stepper input"),
                                              "start session": page.get_by_role("button", name="Start Table VIII session")})
            assert not overlaps, f"at {size}: " + "; ".join(overlaps)
        page.evaluate("document.querySelectorAll('#toasts > *').forEach((e) => e.remove())")
