"""The study report reads as prose: the filter in words, and Fig. 6 timelines whose step labels
do not overlap however long the trial."""

from __future__ import annotations

import re
from datetime import UTC, datetime
from itertools import pairwise

from gaitloop.exports.report import filter_text, timeline_svg
from gaitloop.exports.study_tables import StudyFilter

CHAR_PX = 6.2  # a 10-px system-ui glyph is at most about this wide (digits, arrows, ✓)


def test_an_empty_filter_reads_all_sessions() -> None:
    assert filter_text(StudyFilter()) == "all sessions"


def test_a_filter_reads_as_words_not_a_dict() -> None:
    flt = StudyFilter(date_from=datetime(2026, 3, 1, tzinfo=UTC), kind="closed_loop",
                      subjects=("D-01", "D-02"))
    text = filter_text(flt)
    assert text == ("sessions started from 2026-03-01 00:00 UTC; closed-loop trials only; "
                    "subjects D-01, D-02")
    assert "None" not in text and "{" not in text


def _trial(n_steps: int) -> dict:
    steps = [{"index": k, "ratings_sum": 6 + (k % 5), "response": "agree",
              "algorithm_stop": False, "therapist_physiological": False,
              "applied_setting": "knee_offset", "applied_direction": 1}
             for k in range(n_steps)]
    return {"trial": 1, "subject": "S1", "strategy": "forward", "scenario": None, "steps": steps}


def _label_spans(svg: str) -> list[tuple[float, float]]:
    spans = []
    for x, text in re.findall(r"<text x='([\d.]+)' y='[\d.]+' font-size='10' "
                              r"text-anchor='middle'>([^<]+)</text>", svg):
        if text == "adaptations":
            continue
        half = len(text) * CHAR_PX / 2
        spans.append((float(x) - half, float(x) + half))
    return sorted(spans)


def test_step_labels_of_a_long_trial_do_not_overlap() -> None:
    svg = timeline_svg(_trial(25))
    spans = _label_spans(svg)
    assert len(spans) == 25
    for (_, right), (left, _) in pairwise(spans):
        assert left >= right, "two step labels overlap"


def test_a_short_trial_keeps_the_standard_width() -> None:
    assert "width='320'" in timeline_svg(_trial(4))
