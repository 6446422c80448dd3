"""Accessibility and tablet-layout checks for the browser tests.

- :func:`audit` injects the vendored axe-core (``vendor/axe-core``, MPL-2.0) into the page and
  runs the WCAG 2.0/2.1 level A and AA rules plus axe's best-practice rules (landmarks, heading
  order, one ``<main>``); any violation fails the test with its rule id, impact and the CSS
  selectors of the offending elements.
- :func:`tab_order` walks the page with the Tab key and checks that every visible, enabled
  control is reached and shows a focus indicator.
- :func:`check_tablet_layout` and friends check a 1024×768 viewport: no horizontal scrolling of
  the page, key controls inside the viewport and not covered by anything, touch targets of at
  least 44×44 CSS px (WCAG 2.1 SC 2.5.5 Target Size, AAA; large targets for touch use on a tablet).
"""

from __future__ import annotations

from pathlib import Path

AXE = Path(__file__).resolve().parent / "vendor" / "axe-core" / "axe.min.js"
TABLET = {"width": 1024, "height": 768}
DESKTOP = {"width": 1280, "height": 800}
TOUCH_PX = 44  # WCAG 2.1 SC 2.5.5 (Target Size): at least 44 by 44 CSS pixels

# WCAG 2.0 + 2.1, levels A and AA; best-practice adds landmark, region and heading-order rules.
TAGS = ["wcag2a", "wcag2aa", "wcag21a", "wcag21aa", "best-practice"]

# Rules switched off, each with its reason (none may be switched off to hide a real problem).
DISABLED: dict[str, str] = {}

# What the audit leaves out, with the reason.
EXCLUDE = [
    # The 3D view is viser's own web client on its own port, embedded as an <iframe>: third-party
    # markup that this app does not write. The <iframe> element itself (its title) is audited.
    "#viewer-3d iframe",
]


def _inject(page) -> None:  # type: ignore[no-untyped-def]
    if not page.evaluate("typeof window.axe === 'object'"):
        # evaluated through the DevTools protocol, which the app's Content-Security-Policy
        # (script-src 'self') does not govern; an injected <script> tag would be blocked
        page.evaluate("(source) => { (0, eval)(source); }", AXE.read_text(encoding="utf-8"))


def violations(page) -> list[dict]:  # type: ignore[no-untyped-def]
    """axe-core's violations of the current page (rules of :data:`TAGS`)."""
    _inject(page)
    return page.evaluate(
        """async ([tags, disabled, exclude]) => {
            const rules = Object.fromEntries(disabled.map((id) => [id, { enabled: false }]));
            const out = await axe.run({ exclude: exclude.map((s) => [s]) }, {
                runOnly: { type: "tag", values: tags }, rules, iframes: false,
                resultTypes: ["violations"],
            });
            return out.violations.map((v) => ({
                id: v.id, impact: v.impact, help: v.help,
                nodes: v.nodes.map((n) => ({ target: n.target.join(" "), summary: n.failureSummary })),
            }));
        }""",
        [TAGS, list(DISABLED), EXCLUDE],
    )


def format_violations(found: list[dict]) -> str:
    lines = []
    for v in found:
        lines.append(f"{v['id']} [{v['impact']}]: {v['help']}")
        for n in v["nodes"][:8]:
            summary = " ".join((n["summary"] or "").split())
            lines.append(f"    {n['target']}  —  {summary[:220]}")
        if len(v["nodes"]) > 8:
            lines.append(f"    … and {len(v['nodes']) - 8} more")
    return "\n".join(lines)


def audit(page, where: str) -> None:  # type: ignore[no-untyped-def]
    """Fail with a readable list when axe-core finds any violation on the page."""
    found = violations(page)
    assert not found, f"accessibility violations in {where}:\n{format_violations(found)}"


# --- keyboard -------------------------------------------------------------------------------------

_MARK_CONTROLS = """() => {
    const sel = 'a[href], button, input, select, textarea, [tabindex]:not([tabindex="-1"])';
    const list = [...document.querySelectorAll(sel)].filter((el) =>
        !el.disabled && !el.closest('[inert]') && el.checkVisibility({ visibilityProperty: true }) &&
        !(el.type === 'hidden'));
    list.forEach((el, i) => el.setAttribute('data-a11y-control', String(i)));
    return list.map((el) => ({ i: el.getAttribute('data-a11y-control'), tag: el.tagName.toLowerCase(),
        name: (el.getAttribute('aria-label') || el.textContent || el.id || el.name || '').trim().slice(0, 60) }));
}"""

# The focused element must show an outline at least 2 px wide whose colour has a contrast of at
# least 3:1 with the background around it (WCAG 2.1 SC 2.4.7 Focus Visible with SC 1.4.11
# Non-text Contrast; relative luminance and contrast ratio as defined in WCAG 2.1).
_FOCUSED = """() => {
    const el = document.activeElement;
    if (!el || el === document.body) return null;
    const rgb = (c) => (c.match(/[\\d.]+/g) || []).map(Number);
    const lum = ([r, g, b]) => [r, g, b].map((v) => { v /= 255;
        return v <= 0.04045 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4; })
        .reduce((a, v, i) => a + v * [0.2126, 0.7152, 0.0722][i], 0);
    let bg = [255, 255, 255];
    for (let p = el.parentElement; p; p = p.parentElement) {
        const c = rgb(getComputedStyle(p).backgroundColor);
        if (c.length === 3 || (c.length === 4 && c[3] > 0.5)) { bg = c.slice(0, 3); break; }
    }
    const s = getComputedStyle(el);
    const [l1, l2] = [lum(rgb(s.outlineColor).slice(0, 3)), lum(bg)].sort((a, b) => b - a);
    const contrast = (l1 + 0.05) / (l2 + 0.05);
    const outline = s.outlineStyle !== 'none' && parseFloat(s.outlineWidth) >= 2;
    return { i: el.getAttribute('data-a11y-control'), tag: el.tagName.toLowerCase(),
             visible: outline && contrast >= 3, contrast: Math.round(contrast * 100) / 100,
             name: (el.getAttribute('aria-label') || el.textContent || el.id || '').trim().slice(0, 60) };
}"""


def tab_order(page, max_presses: int = 400) -> dict:  # type: ignore[no-untyped-def]
    """Press Tab from the top of the page until the focus wraps; returns the controls that were
    never reached and the reached ones without a visible focus indicator (see ``_FOCUSED``)."""
    controls = page.evaluate(_MARK_CONTROLS)
    page.evaluate("() => { document.activeElement?.blur(); window.scrollTo(0, 0); }")
    # start from this document, also when an embedded frame (the 3D viewer) holds the focus
    page.evaluate("""() => { const b = document.body; b.setAttribute('tabindex', '-1');
        b.focus(); b.removeAttribute('tabindex'); }""")
    reached: dict[str, dict] = {}
    order: list[str] = []
    first = None
    for _ in range(max_presses):
        page.keyboard.press("Tab")
        f = page.evaluate(_FOCUSED)
        if f is None:
            continue
        key = f["i"] or f"{f['tag']}:{f['name']}"
        order.append(f"{key} {f['tag']} {f['name'][:30]}")
        if key == first:
            break  # wrapped round to the first stop
        first = first or key
        reached.setdefault(key, f)
        if all(c["i"] in reached for c in controls) and len(reached) >= len(controls):
            break
    missing = [c for c in controls if c["i"] not in reached]
    invisible = [f for f in reached.values() if f["i"] and not f["visible"]]
    return {"controls": controls, "missing": missing, "invisible": invisible, "order": order}


def assert_tab_reaches_everything(page, where: str) -> None:  # type: ignore[no-untyped-def]
    out = tab_order(page)
    assert out["controls"], f"{where}: no controls found"
    assert not out["missing"], f"{where}: not reachable with Tab: {out['missing']}"
    assert not out["invisible"], f"{where}: no visible focus indicator: {out['invisible']}"


# --- 1024×768 layout ------------------------------------------------------------------------------


def no_horizontal_scroll(page) -> tuple[int, int]:  # type: ignore[no-untyped-def]
    """(scrollWidth, clientWidth) of the page's scrolling element."""
    return tuple(page.evaluate(
        "() => [document.scrollingElement.scrollWidth, document.scrollingElement.clientWidth]"))


def _box_problem(locator, min_px: int | None) -> str | None:  # type: ignore[no-untyped-def]
    """Why the element is not fully visible, uncovered and (optionally) large enough; or None."""
    locator.scroll_into_view_if_needed()
    return locator.evaluate(
        """(el, minPx) => {
            const r = el.getBoundingClientRect();
            const vw = document.documentElement.clientWidth, vh = window.innerHeight;
            if (r.width === 0 || r.height === 0) return 'not rendered';
            if (r.left < -1 || r.top < -1 || r.right > vw + 1 || r.bottom > vh + 1)
                return `outside the viewport: ${JSON.stringify([r.left, r.top, r.right, r.bottom])} of ${vw}×${vh}`;
            const card = el.parentElement?.closest('.card, .trial-bar');
            if (card) {
                const c = card.getBoundingClientRect();
                if (r.left < c.left - 1 || r.right > c.right + 1)
                    return `sticks out of its card: ${JSON.stringify([r.left, r.right])} beyond ${JSON.stringify([c.left, c.right])}`;
            }
            if (minPx && (r.width < minPx - 0.01 || r.height < minPx - 0.01))
                return `smaller than ${minPx}×${minPx} px: ${r.width.toFixed(1)}×${r.height.toFixed(1)}`;
            for (const [fx, fy] of [[0.5, 0.5], [0.15, 0.15], [0.85, 0.15], [0.15, 0.85], [0.85, 0.85]]) {
                const x = r.left + fx * r.width, y = r.top + fy * r.height;
                const hit = document.elementFromPoint(x, y);
                if (!hit || !(hit === el || el.contains(hit) || hit.contains(el) && hit.tagName === 'LABEL'))
                    return `covered at (${x.toFixed(0)}, ${y.toFixed(0)}) by ${hit ? hit.tagName.toLowerCase() + (hit.id ? '#' + hit.id : '') + (hit.className ? '.' + String(hit.className).split(' ').join('.') : '') : 'nothing'}`;
            }
            return null;
        }""",
        min_px or 0,
    )


def check_controls(locators: dict, min_px: int | None = None) -> list[str]:
    """Problems of each named locator (all its matches); an empty list when every one is fine."""
    problems = []
    for name, loc in locators.items():
        n = loc.count()
        if n == 0:
            problems.append(f"{name}: not found")
        for i in range(n):
            why = _box_problem(loc.nth(i), min_px)
            if why:
                problems.append(f"{name} #{i}: {why}")
    return problems


def check_tablet_layout(page, where: str, key: dict | None = None,  # type: ignore[no-untyped-def]
                        touch: dict | None = None) -> None:
    """At 1024×768: no horizontal page scroll; ``key`` controls fully in view, inside their card
    and uncovered; ``touch`` controls also at least 44×44 CSS px."""
    page.set_viewport_size(TABLET)
    page.evaluate("document.querySelectorAll('#toasts > *').forEach((e) => e.remove())")
    scroll_w, client_w = no_horizontal_scroll(page)
    problems = [] if scroll_w <= client_w else [f"page scrolls sideways: {scroll_w} > {client_w} px"]
    problems += check_controls(key or {})
    problems += check_controls(touch or {}, TOUCH_PX)
    assert not problems, f"{where} at 1024×768:\n" + "\n".join(problems)


def audit_both_sizes(page, where: str, key: dict | None = None,  # type: ignore[no-untyped-def]
                     touch: dict | None = None, shot: str | None = None) -> None:
    """Audit at 1280×800 (and no sideways scrolling there); at 1024×768 check the layout
    (:func:`check_tablet_layout`), save the tablet screenshot ``shot`` for the guides and audit
    again (what is shown can change with the width); then back to 1280×800."""
    from tests.browser.conftest import screenshot

    audit(page, f"{where} (1280×800)")
    scroll_w, client_w = no_horizontal_scroll(page)
    assert scroll_w <= client_w, f"{where} at 1280×800 scrolls sideways: {scroll_w} > {client_w} px"
    check_tablet_layout(page, where, key=key, touch=touch)
    if shot:
        page.evaluate("() => document.activeElement?.blur()")  # no focus ring in the pictures
        screenshot(page, shot)
    audit(page, f"{where} (1024×768)")
    page.set_viewport_size(DESKTOP)


# --- colour-vision deficiency ---------------------------------------------------------------------

# Machado, Oliveira & Fernandes (2009), "A physiologically-based model for simulation of color
# vision deficiency", IEEE TVCG 15(6):1291–1298 — the severity-1.0 matrices (dichromacy), applied
# to linear RGB.
CVD_MATRICES = {
    "protanopia": ((0.152286, 1.052583, -0.204868), (0.114503, 0.786281, 0.099216),
                   (-0.003882, -0.048116, 1.051998)),
    "deuteranopia": ((0.367322, 0.860646, -0.227968), (0.280085, 0.672501, 0.047413),
                     (-0.011820, 0.042940, 0.968881)),
    "tritanopia": ((1.255528, -0.076749, -0.178779), (-0.078411, 0.930809, 0.147602),
                   (0.004733, 0.691367, 0.303900)),
}


def _linear(c: float) -> float:
    """sRGB component (0–1) to linear light (IEC 61966-2-1)."""
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def _lab(rgb_linear: tuple[float, float, float]) -> tuple[float, float, float]:
    """Linear sRGB (0–1, clipped) to CIE L*a*b* (D65)."""
    r, g, b = (min(1.0, max(0.0, v)) for v in rgb_linear)
    x = (0.4124 * r + 0.3576 * g + 0.1805 * b) / 0.95047
    y = 0.2126 * r + 0.7152 * g + 0.0722 * b
    z = (0.0193 * r + 0.1192 * g + 0.9505 * b) / 1.08883

    def f(t: float) -> float:
        return t ** (1 / 3) if t > (6 / 29) ** 3 else t / (3 * (6 / 29) ** 2) + 4 / 29

    return 116 * f(y) - 16, 500 * (f(x) - f(y)), 200 * (f(y) - f(z))


def parse_css_rgb(text: str) -> tuple[float, float, float]:
    """'rgb(0, 158, 115)' → (0, 158/255, 115/255)."""
    import re

    parts = [float(v) for v in re.findall(r"[\d.]+", text)[:3]]
    return tuple(v / 255 for v in parts)  # type: ignore[return-value]


# The smallest colour difference (CIE76 ΔE*ab) that ✓/✗/? must keep for every simulated
# dichromacy: a judgement — about four just-noticeable differences (JND ≈ 2.3 ΔE*ab, Mahy, Van Eycken
# & Oosterlinck 1994, Color Res. Appl. 19(2):105–121), so the colours tell the answers apart at a
# glance, not only side by side. A plain red/green/blue palette (#2ca02c, #d62728, #1f77b4) fails
# it under deuteranopia (7.3); the Okabe–Ito colours used pass it (lowest 17.0, tritanopia).
MIN_DELTA_E = 10.0


def cvd_delta_e(colours: dict[str, tuple[float, float, float]]) -> dict[str, float]:
    """The smallest CIE76 ΔE*ab between any two of ``colours`` (sRGB 0–1) for normal vision and
    each simulated dichromacy; keys 'normal', 'protanopia', 'deuteranopia', 'tritanopia'."""
    from itertools import combinations

    out = {}
    lin = {k: tuple(_linear(c) for c in v) for k, v in colours.items()}
    for name, m in {"normal": None, **CVD_MATRICES}.items():
        labs = []
        for v in lin.values():
            sim = v if m is None else tuple(sum(m[i][j] * v[j] for j in range(3)) for i in range(3))
            labs.append(_lab(sim))  # type: ignore[arg-type]
        out[name] = min(sum((a - b) ** 2 for a, b in zip(p, q, strict=True)) ** 0.5
                        for p, q in combinations(labs, 2))
    return out
