"""docs/library.md runs: its python blocks, in order and in one namespace, in a temporary folder;
and the number of lines of user code the page states is the number its blocks have."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

PAGE = Path(__file__).resolve().parents[2] / "docs" / "library.md"


def _blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", PAGE.read_text(encoding="utf-8"),
                      re.DOTALL | re.MULTILINE)


def user_lines(blocks: list[str]) -> int:
    """Non-blank lines that are not only a comment."""
    return sum(1 for b in blocks for line in b.splitlines()
               if line.strip() and not line.strip().startswith("#"))


def test_the_page_states_its_line_count():
    """The total in bold, then one count per block ("24 for the plant, 19 for the rater, …")."""
    text = PAGE.read_text(encoding="utf-8")
    stated = re.findall(r"\*\*(\d+) lines of user code\*\*:(.*?)\(the test", text, re.DOTALL)
    assert len(stated) == 1
    total, breakdown = stated[0]
    blocks = _blocks()
    assert int(total) == user_lines(blocks)
    assert [int(n) for n in re.findall(r"(\d+)\s(?:for|to)\s", breakdown)] == [
        user_lines([b]) for b in blocks]


def test_the_walkthrough_runs(tmp_path, monkeypatch, capsys):
    blocks = _blocks()
    assert len(blocks) >= 5
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "library_doc"}
    for i, block in enumerate(blocks):
        exec(compile(block, f"{PAGE.name}[block {i}]", "exec"), namespace)  # noqa: S102
    out = capsys.readouterr().out
    assert "rating samples of 6 subjects" in out
    assert (tmp_path / "study.csv").is_file() and (tmp_path / "subjects.csv").is_file()

    # what the page printed is what its objects hold
    trials, table = namespace["trials"], namespace["table"]
    assert table["overall"]["trials"] == len(trials) == 8
    assert set(table["subjects"]) == {f"N{i + 1}" for i in range(4)}
    for t in trials:
        assert t.recommender == "forward" and 1 <= len(t.steps) <= 13
        assert all(s.ground_truth is None for s in t.steps)  # the toy plant has none
        for a, b in zip(t.steps, t.steps[1:], strict=False):
            moved = np.flatnonzero(a.settings != b.settings)
            assert [namespace["SETTING_KEYS"][k] for k in moved] == [a.setting]
            assert np.sign(b.settings[moved[0]] - a.settings[moved[0]]) == a.direction
