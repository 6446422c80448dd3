"""The optional multi_deviation data-collection protocol."""

from __future__ import annotations

import numpy as np
import pytest

from gaitloop.core.settings import SETTING_HI, SETTING_LO, SETTING_STEPS, SETTINGS
from gaitloop.sim.physiology import ipg_settings
from gaitloop.sim.protocols import (
    PROTOCOLS,
    TABLE_VIII,
    apply_deviation,
    multi_deviation_protocol,
)
from gaitloop.sim.subjects import sample_subjects

STEP, LO, HI = SETTING_STEPS, SETTING_LO, SETTING_HI


@pytest.fixture(scope="module")
def subjects():
    return sample_subjects(6, 5)


def test_seeded_and_same_count_as_table_viii(subjects) -> None:
    s = subjects[0]
    a, b = multi_deviation_protocol(s, seed=3), multi_deviation_protocol(s, seed=3)
    assert len(a) == len(TABLE_VIII) == 32
    assert [p.index for p, _ in a] == list(range(1, 33))
    assert all(pa == pb and np.array_equal(u, v) for (pa, u), (pb, v) in zip(a, b, strict=True))
    c = multi_deviation_protocol(s, seed=4)
    assert not all(np.array_equal(u, v) for (_, u), (_, v) in zip(a, c, strict=True))
    other = multi_deviation_protocol(subjects[1], seed=3)
    assert [p.deviation.keys() for p, _ in a] != [p.deviation.keys() for p, _ in other]
    assert "multi_deviation" in PROTOCOLS


def test_deviations_have_the_stated_size_and_stay_in_range(subjects) -> None:
    n_moved, sizes = [], []
    for s in subjects:
        ipg = ipg_settings(s)
        sets = multi_deviation_protocol(s, seed=11)
        assert sets[0][0].deviation == {} and np.array_equal(sets[0][1], ipg)
        for ps, u in sets[1:]:
            assert ps.group == "multi_deviation"
            assert np.all(u >= LO - 1e-9) and np.all(u <= HI + 1e-9)
            assert all(abs(spec.snap(float(v)) - float(v)) < 1e-9 for spec, v in zip(SETTINGS, u, strict=True))
            steps = np.round((u - ipg) / STEP, 6)
            assert np.allclose(steps, np.round(steps))  # whole grid steps
            moved = np.flatnonzero(steps != 0)
            assert 2 <= moved.size <= 4
            assert np.all(np.abs(steps[moved]) <= 3) and np.all(np.abs(steps[moved]) >= 1)
            assert set(ps.deviation) == {SETTINGS[i].key for i in moved}
            # the recorded deviation reproduces the settings, as for Table VIII (BWS in % of mass)
            np.testing.assert_array_equal(apply_deviation(ipg, ps.deviation, s.mass_kg), u)
            n_moved.append(moved.size)
            sizes.extend(np.abs(steps[moved]).tolist())
    assert set(n_moved) == {2, 3, 4} and set(sizes) == {1.0, 2.0, 3.0}  # the whole stated range
    signs = [np.sign(d) for s in subjects for ps, _ in multi_deviation_protocol(s, seed=11)[1:]
             for d in ps.deviation.values()]
    assert 0.3 < np.mean(np.array(signs) > 0) < 0.7  # random signs


def test_bounds_are_respected_by_flipping_or_shrinking(subjects) -> None:
    s = subjects[2]
    ipg = ipg_settings(s)
    lo, hi = ipg - STEP, ipg + 3 * STEP  # at most one step down, three up
    lo[0] = hi[0] = ipg[0]  # hip ROM may not move at all
    for ps, u in multi_deviation_protocol(s, seed=2, bounds=(lo, hi))[1:]:
        assert np.all(u >= lo - 1e-9) and np.all(u <= hi + 1e-9)
        assert "hip_rom" not in ps.deviation
        assert np.count_nonzero(u != ipg) == len(ps.deviation) <= 4


def test_study_walks_the_protocol() -> None:
    from gaitloop.sim.study import simulate_study

    st = simulate_study(1, seed=21, protocol="multi_deviation")
    assert len(st.conditions) == 32 and {c.group for c in st.conditions[1:]} == {"multi_deviation"}
    expected = multi_deviation_protocol(st.subjects[0], seed=_walk_seed(21))
    for c, (_, u) in zip(st.conditions, expected, strict=True):
        np.testing.assert_array_equal(c.settings, u)
    with pytest.raises(ValueError, match="multi_deviation"):
        simulate_study(1, seed=21, protocol="nope")


def _walk_seed(seed: int) -> int:
    """The walk seed simulate_study hands its first subject (same derivation)."""
    s_walk = np.random.SeedSequence(seed).spawn(3)[2]
    return int(s_walk.generate_state(1, dtype=np.uint32)[0])


def test_mixed_is_half_table_viii_half_multi_deviation(subjects) -> None:
    from gaitloop.sim.protocols import data_collection_protocol, mixed_protocol

    s = subjects[3]
    mix = mixed_protocol(s, seed=7)
    assert len(mix) == 32 and [p.index for p, _ in mix] == list(range(1, 33))
    t8 = data_collection_protocol(s)
    for (pm, um), (pt, ut) in zip(mix[:16], t8[::2], strict=True):
        assert pm.group == pt.group and pm.deviation == pt.deviation and np.array_equal(um, ut)
    md = multi_deviation_protocol(s, seed=7)[1:17]
    for (pm, um), (pd, ud) in zip(mix[16:], md, strict=True):
        assert pm.group == "multi_deviation" and pm.deviation == pd.deviation
        assert np.array_equal(um, ud)
