"""The paper's protocols on virtual subjects: the data-collection sets (Table VIII) and the ten
test scenarios (Table VI) turned into physical settings, plus the optional data-collection designs.

The tables themselves are :mod:`gaitloop.core.protocol` (``TABLE_VIII``, ``SCENARIOS``,
``HEURISTIC_RULES``); here they meet a virtual subject's IPG. Each set is walked with the
transient then the rated window of :mod:`gaitloop.core.protocol` (15 s + 60 s, paper Appendix).
BWS deviations are in % of body weight. A deviation is a whole number of recommendation steps;
values are at the device resolution and clipped to Table I.
"""

from __future__ import annotations

import numpy as np

from gaitloop.core.protocol import HEURISTIC_RULES, SCENARIOS, TABLE_VIII, ProtocolSet, Scenario
from gaitloop.core.protocol_designs import (
    MULTI_DEVIATION_SETTINGS,
    MULTI_DEVIATION_STEPS,
    code_seed,
    multi_deviation_design,
    multi_deviation_rng,
    stepped_target,
)
from gaitloop.core.settings import SETTING_HI, SETTING_KEYS, SETTING_LO, SETTINGS

from .physiology import IDX, ipg_settings
from .subjects import Subject

__all__ = [
    "HEURISTIC_RULES",
    "MULTI_DEVIATION_SETTINGS",
    "MULTI_DEVIATION_STEPS",
    "PROTOCOLS",
    "SCENARIOS",
    "SPACE_FILLING_BOX",
    "TABLE_VIII",
    "ProtocolSet",
    "Scenario",
    "apply_deviation",
    "data_collection_protocol",
    "mixed_protocol",
    "multi_deviation_protocol",
    "scenario_settings",
    "space_filling_protocol",
]


def apply_deviation(base: np.ndarray, deviation: dict[str, float], mass_kg: float) -> np.ndarray:
    """base (7,) physical + deviation (BWS in % of body weight) as whole recommendation steps
    (:func:`~gaitloop.core.protocol_designs.stepped_target`), at the device resolution and
    inside the range."""
    out = np.array(base, dtype=float)
    for key, d in deviation.items():
        i = IDX[key]
        out[i] = stepped_target(SETTINGS[i], out[i], d * mass_kg / 100.0 if key == "bws" else d)
    return np.array([spec.quantise(float(v)) for spec, v in zip(SETTINGS, out, strict=True)])


def data_collection_protocol(subject: Subject) -> list[tuple[ProtocolSet, np.ndarray]]:
    """The 32 Table VIII sets for one subject as (set, physical settings (7,)) pairs."""
    ipg = ipg_settings(subject)
    return [(ps, apply_deviation(ipg, ps.deviation, subject.mass_kg)) for ps in TABLE_VIII]


# Space-filling design: the box of Table VIII's single-setting deviations, every set
# varying all seven settings at once (BWS in % of body weight).
SPACE_FILLING_BOX: dict[str, tuple[float, float]] = {
    "hip_rom": (-12.0, 12.0),
    "hip_offset": (-5.0, 8.0),
    "knee_rom": (-15.0, 21.0),
    "knee_offset": (0.0, 8.0),
    "speed": (-1.0, 1.0),
    "orthosis_speed": (-0.05, 0.05),
    "bws": (-30.0, 30.0),
}


def space_filling_protocol(subject: Subject, n_sets: int = 32, seed: int = 0) -> list[tuple[ProtocolSet, np.ndarray]]:
    """An optional data-collection protocol with multi-setting perturbations: set 1 is the IPG,
    sets 2..n a scrambled Sobol design (scipy ``qmc.Sobol``, seeded per subject code) over
    :data:`SPACE_FILLING_BOX` around the subject's IPG, shrunk by half towards the IPG so that
    most sets stay walkable (multi-setting deviations compound), snapped to grid and range.
    Same number of walks (and time) as Table VIII."""
    from scipy.stats import qmc

    sob = qmc.Sobol(len(SETTING_KEYS), scramble=True,
                    seed=np.random.default_rng([seed, code_seed(subject.code)]))
    pts = sob.random(1 << max(0, (n_sets - 1 - 1).bit_length()))[: n_sets - 1]
    ipg = ipg_settings(subject)
    out = [(ProtocolSet(1, "initial", {}), apply_deviation(ipg, {}, subject.mass_kg))]
    for i, p in enumerate(pts):
        dev = {k: 0.5 * (lo + (hi - lo) * float(p[SETTING_KEYS.index(k)]))
               for k, (lo, hi) in SPACE_FILLING_BOX.items()}
        out.append((ProtocolSet(i + 2, "space_filling", dev), apply_deviation(ipg, dev, subject.mass_kg)))
    return out


def multi_deviation_protocol(
    subject: Subject,
    n_sets: int = 32,
    seed: int = 0,
    *,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
    n_settings: tuple[int, int] = MULTI_DEVIATION_SETTINGS,
    n_steps: tuple[int, int] = MULTI_DEVIATION_STEPS,
) -> list[tuple[ProtocolSet, np.ndarray]]:
    """An optional data-collection protocol with multi-setting deviations of trial size.

    Set 1 is the IPG; in each of sets 2..n_sets, k ∈ [n_settings] settings (uniform, chosen
    without replacement among the seven) deviate from the IPG by m ∈ [n_steps] device grid steps
    each (uniform per setting, random sign; BWS in 5-kg device steps). A sign whose value would
    leave the device range (or ``bounds``, physical (7,) lo/hi arrays, e.g. a subject's limits)
    is flipped; if both signs leave it, the magnitude is reduced until one fits (the IPG itself
    is inside). Seeded per subject code, like :func:`space_filling_protocol`; the design itself
    is :func:`gaitloop.core.protocol_designs.multi_deviation_design`. Same number of walks (and
    time) as Table VIII by default.

    Nothing here is derived from :data:`SCENARIOS`: it is a generic random design around the
    subject's initial settings that a clinic can run (every set is a few clicks from the IPG).

    Returns:
        (set, physical settings (7,) on the grid) pairs; ``set.deviation`` holds the realised
        deviations as in Table VIII (physical units, BWS in % of body weight, so
        :func:`apply_deviation` reproduces the settings) and ``set.group`` is
        ``"multi_deviation"``.
    """
    ipg = ipg_settings(subject)
    lo, hi = SETTING_LO, SETTING_HI
    if bounds is not None:
        lo, hi = np.maximum(lo, bounds[0]), np.minimum(hi, bounds[1])
    design = multi_deviation_design(ipg, lo, hi, n_sets, multi_deviation_rng(subject.code, seed),
                                    n_settings=n_settings, n_steps=n_steps)
    out = [(ProtocolSet(1, "initial", {}), ipg.copy())]
    for n, targets in enumerate(design, start=2):
        u = ipg.copy()
        dev: dict[str, float] = {}
        for key, value in targets.items():
            i = IDX[key]
            u[i] = value
            d = float(u[i] - ipg[i])
            dev[key] = d * 100.0 / subject.mass_kg if key == "bws" else round(d, SETTINGS[i].decimals)
        out.append((ProtocolSet(n, "multi_deviation", dev), u))
    return out


def mixed_protocol(subject: Subject, seed: int = 0) -> list[tuple[ProtocolSet, np.ndarray]]:
    """Half Table VIII, half multi-setting deviations, 32 walks as Table VIII: the odd-numbered
    Table VIII sets (1, 3, …, 31: the IPG and one of each pair of single-setting deviations),
    then 16 sets of :func:`multi_deviation_protocol` (its sets 2..17), renumbered 1..32."""
    half = [data_collection_protocol(subject)[i] for i in range(0, len(TABLE_VIII), 2)]
    multi = multi_deviation_protocol(subject, n_sets=len(TABLE_VIII) - len(half) + 1, seed=seed)[1:]
    return [(ProtocolSet(n, ps.group, ps.deviation), u)
            for n, (ps, u) in enumerate(half + multi, start=1)]


PROTOCOLS = ("table8", "space_filling", "multi_deviation", "mixed")


def scenario_settings(subject: Subject, scenario: Scenario) -> np.ndarray:
    """Initial physical settings (7,) of a scenario for a subject."""
    return apply_deviation(ipg_settings(subject), scenario.deviation, subject.mass_kg)

