"""A simulated data-collection study (paper §IV-B and Appendix, Table VIII).

Each subject walks the 32 sets of Table VIII in order on one virtual Lokomat (so every set starts
with the transient left by the previous one); per set 15 s of transient and 60 s of rated walk are
recorded, the features are extracted from the recording exactly as for a real upload
(:func:`gaitloop.core.features.extract_features`, skipping the first 15 s), and two (or more)
virtual therapists rate the four phases of the same walk.

:func:`simulate_study` is the pure entry point used by the CLI and by the demo seeder.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from gaitloop.core.dataset import Dataset
from gaitloop.core.features import extract_features
from gaitloop.core.protocol import TRANSIENT_S, WALK_S
from gaitloop.core.signals import Recording

from .ground_truth import ground_truth
from .physiology import ipg_settings
from .plant import PlantConfig, VirtualLokomat
from .protocols import (
    PROTOCOLS,
    data_collection_protocol,
    mixed_protocol,
    multi_deviation_protocol,
    space_filling_protocol,
)
from .subjects import Subject, chart_body, sample_subjects
from .therapist import RaterProfile, VirtualTherapist, sample_raters, view_walk

__all__ = ["Condition", "SimulatedStudy", "simulate_study"]
Progress = Callable[[int, int], None]


@dataclass
class Condition:
    """One walked and rated setting set.

    Attributes:
        subject: subject code.
        index: set number 1–32 (Table VIII).
        group: Table VIII group name.
        settings: physical settings (7,) in SETTINGS order.
        features: per-leg features, shape (2 legs [left, right], 4 phases, 12).
        ratings: rater name → ratings (4,) in PHASES order.
        ground_truth: combined ground-truth index (lower is better).
        lgps_deg: Lokomat GPS (deg).
        observables: signed observables by name.
        recording: the raw recording (15 s transient + 60 s) when kept.
    """

    subject: str
    index: int
    group: str
    settings: np.ndarray
    features: np.ndarray
    ratings: dict[str, np.ndarray]
    ground_truth: float
    lgps_deg: float
    observables: dict[str, float]
    recording: Recording | None = None

    @property
    def features_mean(self) -> np.ndarray:
        """Mean of the two legs, (4, 12) — the paper's symmetric feature vectors."""
        return self.features.mean(axis=0)


@dataclass
class SimulatedStudy:
    """Subjects, raters and conditions of one simulated study (seeded)."""

    seed: int
    subjects: list[Subject]
    raters: list[RaterProfile]
    conditions: list[Condition] = field(default_factory=list)

    def ipg(self) -> dict[str, np.ndarray]:
        """Subject code → IPG settings (7,)."""
        return {s.code: ipg_settings(s) for s in self.subjects}

    def arrays(self) -> dict[str, np.ndarray]:
        """Rating samples as arrays (one row per condition × rater): features (N,4,12) raw
        (mean of legs), settings (N,7), ratings (N,4), subject, condition, rater (N,)."""
        rows = [(c, r) for c in self.conditions for r in sorted(c.ratings)]
        return {
            "features": np.array([c.features_mean for c, _ in rows]),
            "settings": np.array([c.settings for c, _ in rows]),
            "ratings": np.array([c.ratings[r] for c, r in rows]),
            "subject": np.array([c.subject for c, _ in rows]),
            "condition": np.array([f"{c.subject}/{c.index:02d}" for c, _ in rows]),
            "rater": np.array([r for _, r in rows]),
        }

    def to_dataset(self):
        """The study as a :class:`gaitloop.core.dataset.Dataset`."""

        a = self.arrays()
        return Dataset(
            features=a["features"],
            settings=a["settings"],
            ratings=a["ratings"],
            subject=a["subject"],
            condition=a["condition"],
            rater=a["rater"],
            physiological=self.ipg(),
            anthropometrics=self.anthropometrics(),
        )

    def anthropometrics(self) -> dict[str, np.ndarray]:
        """Subject code → [height m, mass kg] (2,), rounded as in the subjects table (what a
        clinic records; :func:`gaitloop.formats.simulated_study.study_tables`)."""
        return {s.code: np.array(chart_body(s)) for s in self.subjects}


def simulate_subject(
    subject: Subject,
    raters: list[VirtualTherapist],
    seed: int,
    *,
    keep_recordings: bool = False,
    config: PlantConfig | None = None,
    protocol: str = "table8",
) -> list[Condition]:
    """Walk and rate the 32 sets of one subject (Table VIII, or the optional space-filling
    multi-setting design of :func:`~gaitloop.sim.protocols.space_filling_protocol`, or the
    trial-sized multi-setting deviations of
    :func:`~gaitloop.sim.protocols.multi_deviation_protocol`)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
    if protocol == "table8":
        protocol_sets = data_collection_protocol(subject)
    elif protocol == "space_filling":
        protocol_sets = space_filling_protocol(subject, seed=seed)
    elif protocol == "multi_deviation":
        protocol_sets = multi_deviation_protocol(subject, seed=seed)
    elif protocol == "mixed":
        protocol_sets = mixed_protocol(subject, seed=seed)
    else:
        raise ValueError(f"unknown protocol {protocol!r} ({', '.join(PROTOCOLS)})")
    plant = VirtualLokomat(subject, protocol_sets[0][1], seed=seed, config=config)
    out = []
    for ps, u in protocol_sets:
        plant.set_settings(u)
        rec = plant.record(WALK_S).validated()
        feats = extract_features(rec, skip_s=TRANSIENT_S)
        per_leg = np.stack([feats.leg("left"), feats.leg("right")])
        view = view_walk(subject, u, rng)
        gt = ground_truth(subject, u)
        out.append(
            Condition(
                subject=subject.code,
                index=ps.index,
                group=ps.group,
                settings=u.copy(),
                features=per_leg,
                ratings={t.name: t.rate(view) for t in raters},
                ground_truth=gt.index,
                lgps_deg=gt.lgps_deg,
                observables=view.observables.as_dict(),
                recording=rec if keep_recordings else None,
            )
        )
    return out


def simulate_study(
    n_subjects: int,
    seed: int,
    raters: int = 2,
    progress: Progress | None = None,
    *,
    keep_recordings: bool = False,
    protocol: str = "table8",
) -> SimulatedStudy:
    """Simulate the data-collection study of the paper.

    Args:
        n_subjects: number of virtual subjects (paper: 16).
        seed: master seed; subjects, raters, plant noise and ratings all derive from it.
        raters: number of virtual therapists rating every walk (2 by default).
        progress: optional callback ``progress(done_subjects, n_subjects)``.
        keep_recordings: keep the raw 75-s recordings (memory: ~1.4 MB per condition).
        protocol: "table8" (the paper's), "space_filling" (a space-filling multi-setting design) or
            "multi_deviation" (2–4 settings × 1–3 grid steps per set) or "mixed" (half
            Table VIII, half multi_deviation); the subjects, raters and seeds are the same for
            all.
    """
    ss = np.random.SeedSequence(seed)
    s_subj, s_rater, s_walk = ss.spawn(3)
    subjects = sample_subjects(n_subjects, np.random.default_rng(s_subj), prefix="S")
    rater_rng = np.random.default_rng(s_rater)
    profiles = sample_raters(raters, rater_rng)
    therapists = [
        VirtualTherapist(p, np.random.default_rng(rater_rng.integers(2**63))) for p in profiles
    ]
    study = SimulatedStudy(seed, subjects, profiles)
    walk_seeds = s_walk.generate_state(n_subjects, dtype=np.uint32)
    for i, subject in enumerate(subjects):
        study.conditions.extend(
            simulate_subject(subject, therapists, int(walk_seeds[i]), keep_recordings=keep_recordings,
                             protocol=protocol)
        )
        if progress is not None:
            progress(i + 1, n_subjects)
    return study
