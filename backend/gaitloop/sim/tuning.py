"""Tuning the forward strategy on closed-loop trials of the *training* subjects, never on the
test subjects and never on Table V.

:func:`training_subjects` regenerates the virtual subjects of a simulated study from its seed
(``simulate_study`` draws them from the first child of ``SeedSequence(seed)``) and checks them
against the study's subjects table (height and mass), so that tuning runs on exactly the people
whose data trained the model.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .subjects import Subject, sample_subjects

__all__ = ["training_subjects"]

def training_subjects(seed: int, subjects_table: Sequence[Mapping[str, Any]]) -> list[Subject]:
    """The virtual subjects of ``simulate_study(len(subjects_table), seed)``; raises ValueError
    when they do not match the table (the data did not come from that simulated study)."""
    n = len(subjects_table)
    s_subj = np.random.SeedSequence(int(seed)).spawn(3)[0]
    subs = sample_subjects(n, np.random.default_rng(s_subj), prefix="S")
    for s, row in zip(subs, subjects_table, strict=True):
        if s.code != row["subject"] or abs(s.height_m - float(row["height_m"])) > 2e-3 \
                or abs(s.mass_kg - float(row["mass_kg"])) > 0.2:
            raise ValueError(f"subject {row['subject']} does not match simulate_study(seed={seed})")
    return subs
