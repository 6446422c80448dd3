"""The pure multi_deviation design (core.protocol_designs)."""

from __future__ import annotations

import numpy as np

from gaitloop.core.protocol_designs import (
    code_seed,
    multi_deviation_design,
    multi_deviation_rng,
)
from gaitloop.core.settings import SETTING_HI, SETTING_KEYS, SETTING_LO, SETTING_STEPS, SETTINGS

STEP, LO, HI = SETTING_STEPS, SETTING_LO, SETTING_HI
IPG = np.array([41.0, 3.0, 59.0, 2.0, 2.0, 0.6, 25.0])


def _steps(targets: dict[str, float], ipg: np.ndarray) -> dict[str, float]:
    return {k: (v - ipg[SETTING_KEYS.index(k)]) / STEP[SETTING_KEYS.index(k)]
            for k, v in targets.items()}


def test_size_grid_and_range() -> None:
    design = multi_deviation_design(IPG, LO, HI, 32, multi_deviation_rng("S-001", 0))
    assert len(design) == 31
    counts, sizes = set(), set()
    for targets in design:
        assert 2 <= len(targets) <= 4
        assert list(targets) == [k for k in SETTING_KEYS if k in targets]  # setting order
        for key, v in targets.items():
            spec = SETTINGS[SETTING_KEYS.index(key)]
            assert abs(spec.snap(v) - v) < 1e-9 and spec.lo - 1e-9 <= v <= spec.hi + 1e-9
        st = _steps(targets, IPG)
        assert all(abs(s - round(s)) < 1e-6 and 1 <= abs(round(s)) <= 3 for s in st.values())
        counts.add(len(targets))
        sizes.update(abs(round(s)) for s in st.values())
    assert counts == {2, 3, 4} and sizes == {1, 2, 3}


def test_seeded_by_code_and_seed() -> None:
    a = multi_deviation_design(IPG, LO, HI, 32, multi_deviation_rng("S-001", 0))
    assert a == multi_deviation_design(IPG, LO, HI, 32, multi_deviation_rng("S-001", 0))
    assert a != multi_deviation_design(IPG, LO, HI, 32, multi_deviation_rng("S-001", 1))
    assert a != multi_deviation_design(IPG, LO, HI, 32, multi_deviation_rng("S-002", 0))
    assert code_seed("S-001") == int.from_bytes(b"-001", "little")
    assert code_seed("ab") == int.from_bytes(b"\0\0ab", "little")


def test_flips_shrinks_and_drops_at_the_limits() -> None:
    lo, hi = IPG - STEP, IPG + 3 * STEP
    lo[0] = hi[0] = IPG[0]  # hip ROM cannot move
    hi[6] = IPG[6]  # BWS may only go down, by one step
    for targets in multi_deviation_design(IPG, lo, hi, 200, np.random.default_rng(4)):
        assert "hip_rom" not in targets
        st = _steps(targets, IPG)
        assert all(-1 - 1e-6 <= s <= 3 + 1e-6 for s in st.values())
        assert st.get("bws", -1) == -1
        assert 1 <= len(targets) <= 4  # hip ROM chosen but dropped leaves fewer
