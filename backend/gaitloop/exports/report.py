"""One printable HTML page per study: Table VII (all trials and per strategy), the ✓/✗/?
agreement per therapist and per setting, inter-rater agreement per phase, and one timeline per
trial in the style of the paper's Fig. 6 (inline SVG, no scripts, no external files).

Timeline: sum of the four ratings (4–12, y) over the number of applied changes (x); each point
is labelled with the change applied after it (``s3↑`` = Table I setting 3 up one step) and the
answer to the recommendation made there (✓ agree, ✗ disagree, ? unsure); a square marks where
the therapist judged the gait physiological, a diamond where the algorithm said stop.
"""

from __future__ import annotations

from datetime import UTC, datetime
from html import escape
from typing import Any

from sqlalchemy.orm import Session

from gaitloop import __version__
from gaitloop.core.settings import SETTING_KEYS
from gaitloop.exports.study_tables import (
    StudyFilter,
    interrater,
    records_from_rows,
    response_agreement,
    study_table7,
    trial_rows,
)

__all__ = ["filter_text", "render_report", "timeline_svg"]

MARK = {"agree": "✓", "disagree": "✗", "unsure": "?"}
CSS = """
body{font:14px/1.4 system-ui,sans-serif;margin:2rem;color:#111;max-width:60rem}
h1{font-size:1.5rem}h2{font-size:1.2rem;margin-top:2rem;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:.5rem 0 1rem}th,td{border:1px solid #bbb;padding:.2rem .5rem}
td.num{text-align:right;font-variant-numeric:tabular-nums}tr.overall{font-weight:bold}
.trials{display:grid;grid-template-columns:repeat(auto-fill,minmax(21rem,1fr));gap:1rem}
figure{margin:0;break-inside:avoid}figcaption{font-size:12px;color:#444}
figure.wide{grid-column:1/-1}svg.timeline{max-width:100%;height:auto}
.muted{color:#555;font-size:12px}
@media print{body{margin:0}h2{break-after:avoid}}
"""


def _f(v: Any, digits: int = 1, pct: bool = False) -> str:
    if v is None:
        return "–"
    return f"{v:.{digits}f}{' %' if pct else ''}"


def _table(head: list[str], rows: list[list[str]], overall_last: bool = False,
           testid: str = "") -> str:
    h = "".join(f"<th scope='col'>{escape(c)}</th>" for c in head)
    body = []
    for i, r in enumerate(rows):
        cls = " class='overall'" if overall_last and i == len(rows) - 1 else ""
        cells = "".join((f"<th scope='row'>{escape(c)}</th>" if j == 0 else
                         f"<td class='num'>{escape(c)}</td>") for j, c in enumerate(r))
        body.append(f"<tr{cls}>{cells}</tr>")
    tid = f" data-testid='{testid}'" if testid else ""
    return f"<table{tid}><thead><tr>{h}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _t7_rows(t7: dict[str, Any], bodies: dict[str, Any]) -> list[list[str]]:
    def row(label: str, r: dict[str, Any]) -> list[str]:
        return [label, str(r["trials"]), _f(r["apt"]), _f(r["improved"], 0, True),
                _f(r["not_degraded"], 0, True), str(r["not_reached"]), _f(r["apt_algorithm"]),
                str(r["agree"]), str(r["disagree"]), str(r["unsure"])]

    out = []
    for code, r in t7["subjects"].items():
        b = bodies.get(code) or {}
        body = f" ({b.get('height_cm'):g} cm, {b.get('weight_kg'):g} kg, {b.get('sex')})" \
            if b else ""
        out.append(row(code + body, r))
    out.append(row("Overall", t7["overall"]))
    return out


#: horizontal room per step of a timeline (px): its label, e.g. ``s3↑ ✓`` (at most 5 characters
#: of a 10-px font, about 6 px each), never reaches the next step's
STEP_PX = 34
TIMELINE_WIDTH = 320  # px, the least width of a timeline


def filter_text(flt: StudyFilter) -> str:
    """The filter in words, e.g. ``sessions started from 2026-01-01; closed-loop trials;
    subjects D-01, D-02`` (``all sessions`` when nothing is filtered)."""
    parts = []
    if flt.date_from or flt.date_to:
        span = (f"from {flt.date_from:%Y-%m-%d %H:%M}" if flt.date_from else "")
        span += (" " if flt.date_from and flt.date_to else "")
        span += (f"until {flt.date_to:%Y-%m-%d %H:%M}" if flt.date_to else "")
        parts.append(f"sessions started {span} UTC")
    if flt.kind:
        parts.append({"closed_loop": "closed-loop trials only",
                      "data_collection": "data-collection sessions only"}.get(
                          flt.kind, f"sessions of kind {flt.kind}"))
    if flt.subjects:
        parts.append(("subject " if len(flt.subjects) == 1 else "subjects ")
                     + ", ".join(flt.subjects))
    return "; ".join(parts) if parts else "all sessions"


T7_HEAD = ["Subject (body type)", "Trials", "APT", "Improved", "Not degraded", "Not reached",
           "APT (algorithm)", "✓", "✗", "?"]


def timeline_svg(trial: dict[str, Any], width: int = TIMELINE_WIDTH, height: int = 180) -> str:
    """Fig. 6-style timeline of one trial: its rated steps, each at its own step index (an
    unrated step leaves a gap in the x positions, not a renumbering). ``width`` is the least
    width (px): a long trial is drawn wider, :data:`STEP_PX` per step, so labels never overlap."""
    records, _ = records_from_rows([trial])
    ordered = sorted(trial["steps"], key=lambda s: s["index"])
    steps = [s for s in ordered if s["ratings_sum"] is not None]
    left, right, top, bottom = 34, 12, 14, 26
    n = max(len(ordered) - 1, 1)
    width = max(width, left + right + STEP_PX * n)
    x = lambda k: left + (width - left - right) * k / n
    y = lambda v: top + (height - top - bottom) * (12 - v) / 8
    parts = [(f"<svg class='timeline' role='img' viewBox='0 0 {width} {height}' width='{width}' "
              f"height='{height}' xmlns='http://www.w3.org/2000/svg' "
              f"aria-label='Trial {trial['trial']}: sum of ratings over adaptations'>")]
    for v in range(4, 13, 2):
        parts.append(f"<line x1='{left}' x2='{width - right}' y1='{y(v):.1f}' y2='{y(v):.1f}' "
                     f"stroke='#ddd'/><text x='{left - 4}' y='{y(v) + 4:.1f}' font-size='10' "
                     f"text-anchor='end'>{v}</text>")
    parts.append(f"<text x='{(left + width - right) / 2}' y='{height - 4}' font-size='10' "
                 f"text-anchor='middle'>adaptations</text>")
    if steps:
        pts = " ".join(f"{x(s['index']):.1f},{y(s['ratings_sum']):.1f}" for s in steps)
        parts.append(f"<polyline points='{pts}' fill='none' stroke='#1f5fa8' stroke-width='2'/>")
    therapist = records[0].first("therapist_physiological") if records else None
    algorithm = records[0].first("algorithm_stop") if records else None
    for s in steps:
        k = s["index"]
        cx, cy = x(k), y(s["ratings_sum"])
        parts.append(f"<circle cx='{cx:.1f}' cy='{cy:.1f}' r='3.5' fill='#1f5fa8'/>")
        label = []
        if s["applied_setting"]:
            arrow = "↑" if s["applied_direction"] > 0 else "↓"
            label.append(f"s{SETTING_KEYS.index(s['applied_setting']) + 1}{arrow}")
        if s["response"]:
            label.append(MARK[s["response"]])
        if label:
            parts.append(f"<text x='{cx:.1f}' y='{cy - 7:.1f}' font-size='10' "
                         f"text-anchor='middle'>{escape(' '.join(label))}</text>")
        if k == therapist:
            parts.append(f"<rect x='{cx - 6:.1f}' y='{cy + 6:.1f}' width='8' height='8' "
                         f"fill='#2a7d2a'><title>therapist: physiological</title></rect>")
        if k == algorithm:
            parts.append(f"<path d='M{cx + 6:.1f},{cy + 5:.1f} l5,5 l-5,5 l-5,-5 z' "
                         f"fill='#b85c00'><title>algorithm: stop</title></path>")
    parts.append("</svg>")
    return "".join(parts)


def render_report(db: Session, flt: StudyFilter | None = None, *, n_boot: int = 200,
                  title: str = "gaitloop study report") -> str:
    flt = flt or StudyFilter()
    t7 = study_table7(db, flt)
    agr = response_agreement(db, flt)
    ir = interrater(db, flt, n_boot=n_boot)
    rows = trial_rows(db, flt)
    out = [(f"<!doctype html><html lang='en'><head><meta charset='utf-8'><title>{escape(title)}"
            f"</title><style>{CSS}</style></head><body><h1>{escape(title)}</h1>"),
           (f"<p class='muted'>Generated {datetime.now(UTC):%Y-%m-%d %H:%M} UTC by gaitloop "
            f"{escape(__version__)}. Filter: {escape(filter_text(flt))}. Pseudonymous codes "
            "only. Definitions: docs/research.md.</p>")]
    out.append("<h2>Table VII — closed-loop trials</h2>")
    if t7["all"] is None:
        out.append("<p>No finished trials match.</p>")
    else:
        out.append(f"<p class='muted'>{t7['n_trials']} finished trials ({t7['skipped']} without "
                   "ratings left out). APT: adaptations until the therapist judged the gait "
                   "physiological (trials that never reached it are counted under Not reached). "
                   "Improved / not degraded: share of adaptations after which the sum of the "
                   "four ratings rose / did not fall.</p>")
        out.append(_table(T7_HEAD, _t7_rows(t7["all"], t7["bodies"]), True, "report-table7"))
        for name, t in t7["strategies"].items():
            out.append(f"<h3>Strategy: {escape(name)}</h3>")
            out.append(_table(T7_HEAD, _t7_rows(t, t7["bodies"]), True))
    out.append("<h2>✓ / ✗ / ? — answers to the recommendations</h2>")
    head = ["", "✓ agree", "✗ disagree", "? unsure", "no answer"]

    def counts(label: str, c: dict[str, int]) -> list[str]:
        return [label, str(c["agree"]), str(c["disagree"]), str(c["unsure"]),
                str(c["no_response"])]

    for name, g in [("all strategies", agr["all"]), *agr["strategies"].items()]:
        out.append(f"<h3>{escape(name)}</h3>")
        out.append(_table(["Therapist", *head[1:]],
                          [counts(k, v) for k, v in g["by_therapist"].items()]))
        out.append(_table(["Recommended setting", *head[1:]],
                          [counts(k, v) for k, v in g["by_setting"].items()]
                          + [counts("Overall", g["overall"])], True))
    out.append("<h2>Inter-rater agreement (ratings 1–3 per phase)</h2>")
    if not ir.get("pooled"):
        out.append("<p>No condition was rated by two or more raters.</p>")
    else:
        out.append(f"<p class='muted'>{ir['n_conditions']} conditions rated by ≥ 2 of the raters "
                   f"{escape(', '.join(ir['raters']))}; 95 % percentile bootstrap CIs over "
                   f"conditions ({n_boot} resamples). κ: Cohen's weighted kappa (linear weights) "
                   "per pair; α: Krippendorff's alpha (ordinal), all raters.</p>")

        def ci(v: Any, c: list[Any]) -> str:
            return f"{_f(v, 2)} [{_f(c[0], 2)}, {_f(c[1], 2)}]"

        rows_ir = []
        for phase, s in [*ir["phases"].items(), ("all phases", ir["pooled"])]:
            kappa = "; ".join(f"{'–'.join(p['raters'])}: {ci(p['kappa'], p['kappa_ci'])}"
                              for p in s["pairs"])
            rows_ir.append([phase, str(s["n_units"]), ci(s["exact"], s["exact_ci"]), kappa,
                            ci(s["alpha"], s["alpha_ci"])])
        out.append(_table(["Phase", "Units", "Exact agreement", "Weighted κ", "α (ordinal)"],
                          rows_ir, True, "report-interrater"))
    out.append("<h2>Trials (Fig. 6 style)</h2><div class='trials'>")
    for t in rows:
        cap = (f"Trial {t['trial']} · subject {t['subject']} · {t['strategy']}"
               + (f" · scenario {t['scenario']}" if t["scenario"] else ""))
        svg = timeline_svg(t)
        wide = " class='wide'" if f"width='{TIMELINE_WIDTH}'" not in svg else ""
        out.append(f"<figure{wide}>{svg}<figcaption>{escape(cap)} — ■ therapist: "
                   "physiological, ◆ algorithm: stop</figcaption></figure>")
    out.append("</div></body></html>")
    return "".join(out)
