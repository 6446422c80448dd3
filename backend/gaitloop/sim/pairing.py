"""Per-trial records of a closed-loop run and paired comparisons between two runs.

``gaitloop simulate trials --json`` keeps, besides its aggregates, one compact record per trial
and strategy (:func:`trial_records`), so that two runs on the same test subjects, scenarios,
therapists and walks (same ``--seed``, ``--subjects``, ``--scenarios`` and ``--cap``) can be
compared trial by trial: :func:`paired_reached` counts the trials reached by only one of them
and applies the exact two-sided sign test (binomial, p = ½) to those discordant pairs. Unpaired
differences of two reached shares at n = 100 are within ±4 points of binomial noise; the paired
test removes the between-trial variance both runs share.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from scipy.stats import binomtest

from .trials import TrialResult, ground_truth_of

__all__ = ["paired_reached", "trial_end", "trial_records"]


def trial_end(trial: TrialResult) -> str:
    """How a trial ended: the strategy's stop reason (``"?"`` when it gave none) or ``"cap"``."""
    last = trial.steps[-1]
    return (last.reason or "?") if last.stop else "cap"


def trial_records(trials: Sequence[TrialResult]) -> list[dict[str, Any]]:
    """One record per trial: subject code, scenario number, adaptations applied before the gait
    was first judged physiological (``reached_at``; None when never), adaptations in all, how it
    ended (the strategy's stop reason or ``"cap"``) and the ground-truth index at the start and
    at the end (the simulator's distance from the subject's IPG; lower is better)."""
    out = []
    for t in trials:
        last = t.steps[-1]
        out.append({"subject": t.subject, "scenario": t.scenario, "reached_at": t.reached_at,
                    "adaptations": t.adaptations,
                    "end": trial_end(t),
                    "gt_start": round(float(ground_truth_of(t.steps[0])), 4),
                    "gt_end": round(float(ground_truth_of(last)), 4)})
    return out


def _key(rec: Mapping[str, Any]) -> tuple[str, int]:
    return str(rec["subject"]), int(rec["scenario"])


def paired_reached(a: Sequence[Mapping[str, Any]], b: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Paired comparison of two runs' trial records (:func:`trial_records`) on reached.

    Trials are paired by (subject, scenario); both runs must hold exactly the same pairs (else
    ValueError: they were not run on the same subjects and scenarios). Returns the number of
    pairs, reached counts of each run, the discordant counts ``only_a`` / ``only_b`` and the
    exact two-sided sign-test p-value on them (1.0 without discordant pairs)."""
    ka, kb = {_key(r): r for r in a}, {_key(r): r for r in b}
    if len(ka) != len(a) or len(kb) != len(b):
        raise ValueError("a run holds the same (subject, scenario) twice")
    if ka.keys() != kb.keys():
        missing = sorted(ka.keys() ^ kb.keys())[:3]
        raise ValueError(f"the runs do not hold the same trials (e.g. {missing}); "
                         "use the same --seed, --subjects and --scenarios")
    ra = {k: r["reached_at"] is not None for k, r in ka.items()}
    rb = {k: r["reached_at"] is not None for k, r in kb.items()}
    only_a = sum(ra[k] and not rb[k] for k in ka)
    only_b = sum(rb[k] and not ra[k] for k in ka)
    n_disc = only_a + only_b
    p = 1.0 if n_disc == 0 else float(binomtest(only_a, n_disc, 0.5).pvalue)
    return {"pairs": len(ka), "reached_a": sum(ra.values()), "reached_b": sum(rb.values()),
            "only_a": only_a, "only_b": only_b, "p": p}
