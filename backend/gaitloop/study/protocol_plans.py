"""The data-collection protocols, planned for one subject: the paper's Table VIII (default) and
the optional multi_deviation design.

Table VIII: the 32 sets (deviations from the initial physiological gait, IPG) are
:data:`gaitloop.core.protocol.TABLE_VIII`, the table the simulator walks too, so the virtual study
and the clinic walk the same sets.

* **BWS ±15 % / ±30 %** is read as a percentage of the subject's **body weight** (kg), not of the
  IPG's BWS value. Body-weight support is prescribed clinically as % of body weight; and 15 % of
  a typical IPG BWS (20–40 kg) would be 3–6 kg, about one 5-kg grid step, which could not yield
  the wide range of gaits the protocol is meant to collect (paper §IV-B). A 70-kg subject gets
  ±10/±20 kg (each deviation is a whole number of recommendation steps, 5 kg for BWS, from the
  IPG: :func:`gaitloop.core.protocol_designs.stepped_target`).
* A target outside the device range or the subject's safety bounds is **clipped** to the nearest
  allowed device value (at the setting's resolution), and the set is kept and
  flagged (``adjusted`` lists each setting with requested → applied and the reason); a set whose
  deviation clipping removed entirely is additionally flagged ``no_change`` so the therapist can
  skip it knowingly.

multi_deviation (:func:`plan_multi_deviation`): set 1 the IPG; each of sets 2–32 moves 2–4
random settings by 1–3 device grid steps (:func:`gaitloop.core.protocol_designs.
multi_deviation_design`), drawn inside the device range and the subject's safety bounds, from a
generator seeded by ``(seed, subject code)`` exactly as the simulator's
``multi_deviation_protocol`` (same code, IPG and seed → same sets). The sets then go through the
same planning (grid, clipping, flags) as Table VIII.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gaitloop.core.protocol import TABLE_VIII
from gaitloop.core.protocol_designs import (
    multi_deviation_design,
    multi_deviation_rng,
    stepped_target,
)
from gaitloop.core.settings import SETTING_KEYS, SETTINGS, SettingSpec, setting

__all__ = ["BWS_BASIS", "DEFAULT_PROTOCOL", "PROTOCOLS", "PROTOCOL_DESCRIPTIONS", "PROTOCOL_LABELS",
           "PlannedSet", "deviation_label", "plan_multi_deviation",
           "plan_protocol", "plan_table8"]

PROTOCOLS = ("table8", "multi_deviation")
DEFAULT_PROTOCOL = "table8"
#: What the UI calls each protocol, and what it does (GET /meta).
PROTOCOL_LABELS: dict[str, str] = {"table8": "Table VIII", "multi_deviation": "multi_deviation"}
PROTOCOL_DESCRIPTIONS: dict[str, str] = {
    "table8": "The paper's protocol: one or two settings at a time, by fixed amounts.",
    "multi_deviation": (
        "Optional: set 1 is the IPG; sets 2–32 each move 2–4 random settings by 1–3 device "
        "steps, inside the range and the safety bounds (drawn from the subject code, so the "
        "same plan every time). For training the forward recommender."),
}
assert tuple(PROTOCOL_LABELS) == tuple(PROTOCOL_DESCRIPTIONS) == PROTOCOLS
assert DEFAULT_PROTOCOL in PROTOCOLS
BWS_BASIS = "body_weight"
_SIGNS = {1: "+", -1: "−"}


@dataclass(frozen=True)
class PlannedSet:
    """One planned condition: the target settings and how they were derived."""

    number: int
    group: str
    deviation: dict[str, float]
    requested: dict[str, float]
    settings: dict[str, float]
    adjusted: list[dict[str, Any]] = field(default_factory=list)

    no_change: bool = False
    protocol: str = "table8"
    seed: int | None = None

    @property
    def clipped(self) -> bool:
        """True when a target was moved into the device range or the safety bounds."""
        return any(a["reason"] != "grid" for a in self.adjusted)

    def plan_json(self) -> dict[str, Any]:
        out = {
            "protocol": self.protocol, "set": self.number, "group": self.group,
            "deviation": self.deviation, "bws_basis": BWS_BASIS, "requested": self.requested,
            "adjusted": self.adjusted, "clipped": self.clipped, "no_change": self.no_change,
        }
        if self.seed is not None:
            out["seed"] = self.seed
        return out


def _device_value_within(spec: SettingSpec, value: float, lo: float, hi: float) -> float:
    """The device value (at ``spec.resolution``) nearest ``value`` in [lo, hi] (assumed to
    contain one)."""
    q = spec.quantise(min(max(value, lo), hi))
    if q < lo - 1e-9:
        q = spec.quantise(q + spec.resolution)
    elif q > hi + 1e-9:
        q = spec.quantise(q - spec.resolution)
    return q


def deviation_label(number: int, deviation: Mapping[str, float]) -> str:
    """E.g. ``Set 13 · bws −30 % BW`` or ``Set 1 · IPG``."""
    if not deviation:
        return f"Set {number} · IPG"
    parts = []
    for key, d in deviation.items():
        unit = "% BW" if key == "bws" else setting(key).unit.replace("-", "")
        parts.append(f"{key} {_SIGNS[1 if d > 0 else -1]}{abs(d):g} {unit}".rstrip())
    return f"Set {number} · " + ", ".join(parts)


def plan_table8(
    ipg: Mapping[str, float],
    weight_kg: float,
    bounds: Mapping[str, tuple[float, float]] | None = None,
) -> list[PlannedSet]:
    """The 32 Table VIII sets relative to ``ipg`` for a subject of ``weight_kg``.

    Args:
        ipg: the seven adapted settings of the initial physiological gait (validated).
        weight_kg: body weight (BWS deviations are % of it).
        bounds: the subject's safety bounds ``{key: (lo, hi)}``.
    """
    return [_plan_set(ps.index, ps.group, ps.deviation, ipg, weight_kg, bounds or {})
            for ps in TABLE_VIII]


def _plan_set(
    number: int,
    group: str,
    deviation: Mapping[str, float],
    ipg: Mapping[str, float],
    weight_kg: float,
    bounds: Mapping[str, tuple[float, float]],
    protocol: str = "table8",
    seed: int | None = None,
) -> PlannedSet:
    """One set: IPG + deviation (BWS in % of body weight) in whole steps, clipped, flagged."""
    requested: dict[str, float] = {}
    settings = {k: float(ipg[k]) for k in SETTING_KEYS}
    adjusted: list[dict[str, Any]] = []
    for key, d in deviation.items():
        spec = setting(key)
        want = float(ipg[key]) + (d * weight_kg / 100.0 if key == "bws" else d)
        want = round(want, spec.decimals + 3)
        requested[key] = want
        lo, hi = spec.lo, spec.hi
        reason = "device range"
        if key in bounds:
            b_lo, b_hi = bounds[key]
            if want < b_lo - 1e-9 or want > b_hi + 1e-9:
                reason = "safety bounds"
            lo, hi = max(lo, b_lo), min(hi, b_hi)
        applied = _device_value_within(
            spec, stepped_target(spec, float(ipg[key]), want - float(ipg[key])), lo, hi)
        settings[key] = applied
        if want < lo - 1e-9 or want > hi + 1e-9:
            adjusted.append({"key": key, "requested": want, "applied": applied,
                             "reason": reason})
        elif not math.isclose(applied, want, abs_tol=1e-6):
            adjusted.append({"key": key, "requested": want, "applied": applied,
                             "reason": "grid"})
    no_change = bool(deviation) and all(
        math.isclose(settings[k], float(ipg[k]), abs_tol=1e-9) for k in deviation
    )
    return PlannedSet(number, group, dict(deviation), requested, settings, adjusted, no_change,
                      protocol, seed)


def plan_multi_deviation(
    ipg: Mapping[str, float],
    weight_kg: float,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    *,
    code: str,
    seed: int = 0,
    n_sets: int = len(TABLE_VIII),
) -> list[PlannedSet]:
    """The optional multi_deviation protocol: 32 sets relative to ``ipg`` (set 1 the IPG).

    Args:
        ipg: the seven adapted settings of the initial physiological gait (validated, on grid).
        weight_kg: body weight (the recorded BWS deviation is in % of it, as in Table VIII).
        bounds: the subject's safety bounds ``{key: (lo, hi)}``; the design stays inside them
            and the device range.
        code: the subject code; with ``seed`` it seeds the design (reproducible plans).
        seed: the design seed (default 0).
    """
    bounds = bounds or {}
    base = np.array([float(ipg[k]) for k in SETTING_KEYS])
    lo = np.array([max(s.lo, bounds.get(s.key, (s.lo, s.hi))[0]) for s in SETTINGS])
    hi = np.array([min(s.hi, bounds.get(s.key, (s.lo, s.hi))[1]) for s in SETTINGS])
    design = multi_deviation_design(base, lo, hi, n_sets, multi_deviation_rng(code, seed))
    out = [_plan_set(1, "initial", {}, ipg, weight_kg, bounds, "multi_deviation", seed)]
    for n, targets in enumerate(design, start=2):
        dev = {k: (v - float(ipg[k])) * 100.0 / weight_kg if k == "bws"
               else round(v - float(ipg[k]), setting(k).decimals) for k, v in targets.items()}
        out.append(_plan_set(n, "multi_deviation", dev, ipg, weight_kg, bounds,
                             "multi_deviation", seed))
    return out


def plan_protocol(
    protocol: str,
    ipg: Mapping[str, float],
    weight_kg: float,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    *,
    code: str = "",
    seed: int | None = None,
) -> list[PlannedSet]:
    """The sets of one of :data:`PROTOCOLS` (``seed`` only for multi_deviation; default 0)."""
    if protocol == "table8":
        return plan_table8(ipg, weight_kg, bounds)
    if protocol == "multi_deviation":
        return plan_multi_deviation(ipg, weight_kg, bounds, code=code, seed=seed or 0)
    raise ValueError(f"unknown protocol {protocol!r}; known: {', '.join(PROTOCOLS)}")
