"""Pure designs of data-collection protocols (no I/O): a set's target value and the
multi-setting deviation design.

Shared by the simulator (:func:`gaitloop.sim.protocols.multi_deviation_protocol`) and the
product's session planner (:func:`gaitloop.study.protocol_plans.plan_multi_deviation`), so the
virtual study and the clinic draw the same sets for the same seed, subject code and IPG.
"""

from __future__ import annotations

import numpy as np

from gaitloop.core.settings import SETTINGS, SettingSpec

__all__ = [
    "MULTI_DEVIATION_SETTINGS",
    "MULTI_DEVIATION_STEPS",
    "code_seed",
    "multi_deviation_design",
    "multi_deviation_rng",
    "stepped_target",
]


def stepped_target(spec: SettingSpec, base: float, delta: float) -> float:
    """``base`` moved by ``delta`` (both in ``spec.unit``), the move rounded to whole
    recommendation steps, unclipped.

    A protocol's deviations are moves of whole steps (Table VIII's BWS ±15 / ±30 % of body weight
    becomes the nearest multiple of 5 kg), relative to the IPG, so an IPG between grid points
    (27.3 kg) keeps its offset and the simulator and the clinic walk the same sets.
    """
    return round(base + round(delta / spec.step) * spec.step, spec.decimals + 2)

# Multi-setting deviations of the size seen in closed-loop trials: each set moves 2–4 randomly
# chosen settings by 1–3 device grid steps each (BWS: 5-kg steps).
MULTI_DEVIATION_SETTINGS: tuple[int, int] = (2, 4)
MULTI_DEVIATION_STEPS: tuple[int, int] = (1, 3)


def code_seed(code: str) -> int:
    """A 32-bit integer from the last four bytes of a subject code (little endian)."""
    return int.from_bytes(code.encode()[-4:].rjust(4, b"\0"), "little")


def multi_deviation_rng(code: str, seed: int = 0) -> np.random.Generator:
    """The generator of the multi_deviation design for a subject code and a seed."""
    return np.random.default_rng([seed, code_seed(code), 5])


def multi_deviation_design(
    ipg: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    n_sets: int,
    rng: np.random.Generator,
    *,
    n_settings: tuple[int, int] = MULTI_DEVIATION_SETTINGS,
    n_steps: tuple[int, int] = MULTI_DEVIATION_STEPS,
) -> list[dict[str, float]]:
    """Targets of sets 2..n_sets of the multi_deviation design around ``ipg``.

    In each set, k ∈ [n_settings] settings (uniform, chosen without replacement among the seven)
    deviate from the IPG by m ∈ [n_steps] device grid steps each (uniform per setting, random
    sign). A sign whose value would leave [lo, hi] is flipped; if both signs leave it, the
    magnitude is reduced until one fits; a setting that cannot move at all (lo = hi = IPG) is
    left out of the set.

    Args:
        ipg: physical settings (7,) on the grid, inside [lo, hi].
        lo, hi: physical (7,) limits (device range intersected with any safety bounds).
        n_sets: number of sets including set 1 (the IPG, not returned).
        rng: the generator (consumed in a fixed order; see :func:`multi_deviation_rng`).

    Returns:
        ``n_sets - 1`` dicts ``{key: target physical value on the grid}`` holding only the moved
        settings (BWS in kg), in setting order.
    """
    ipg = np.asarray(ipg, dtype=float)
    out: list[dict[str, float]] = []
    for _ in range(2, n_sets + 1):
        k = int(rng.integers(n_settings[0], n_settings[1] + 1))
        chosen = sorted(rng.choice(len(SETTINGS), size=k, replace=False).tolist())
        targets: dict[str, float] = {}
        for i in chosen:
            spec = SETTINGS[i]
            m = int(rng.integers(n_steps[0], n_steps[1] + 1))
            sign = 1 if rng.random() < 0.5 else -1
            for mag in range(m, 0, -1):
                fits = [sg for sg in (sign, -sign)
                        if lo[i] - 1e-9 <= ipg[i] + sg * mag * spec.step <= hi[i] + 1e-9]
                if fits:
                    targets[spec.key] = spec.quantise(ipg[i] + fits[0] * mag * spec.step)
                    break
        out.append(targets)
    return out
