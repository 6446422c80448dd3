"""Each Table VI scenario shows its observation on the simulator (docs/simulator.md,
"Protocols")."""

from __future__ import annotations

import numpy as np
import pytest

from gaitloop.sim.observables import OBSERVABLES, observe
from gaitloop.sim.protocols import (
    SCENARIOS,
    TABLE_VIII,
    data_collection_protocol,
    scenario_settings,
)
from gaitloop.sim.subjects import sample_subjects

NAMES = list(OBSERVABLES)
# The observables through which each scenario's Table VI observation shows, with their sign.
INTENDED = {
    1: {"clearance": 1, "knee_peak": -1},
    2: {"step": -1},
    3: {"dragging": 1},
    4: {"hip_flexion": 1, "hs_timing": 1, "hip_posture": 1},
    5: {"hip_range": -1, "hip_posture": -1},
    6: {"bouncing": 1},
    7: {"slipping": 1},
    8: {"buckling": 1},
    9: {"hip_range": 1, "hs_timing": -1, "hip_posture": -1},
    10: {"hip_range": 1, "hs_timing": 1, "slipping": 1, "hip_posture": 1},
}
# Side effects the plant's geometry makes unavoidable (documented in docs/simulator.md): a short,
# extended hip sweep lets the belt drag the foot and lowers the toe; a large hip sweep on a slower
# belt slides the foot; low BWS lowers the pelvis and with it the toe.
KNOWN_SIDE_EFFECTS = {
    5: {"dragging", "clearance", "hs_timing", "hip_flexion"},
    8: {"clearance"},
    9: {"slipping"},
}


@pytest.fixture(scope="module")
def subjects():
    return sample_subjects(24, 2024)


@pytest.mark.parametrize("scenario", SCENARIOS, ids=lambda s: f"scenario{s.number}")
def test_scenario_shows_its_observation(scenario, subjects) -> None:
    scaled = np.median([observe(s, scenario_settings(s, scenario)).scaled for s in subjects], axis=0)
    intended = INTENDED[scenario.number]
    strength = {k: sign * scaled[NAMES.index(k)] for k, sign in intended.items()}
    assert max(strength.values()) >= 2.0, strength
    assert min(strength.values()) >= 1.2, strength
    allowed = KNOWN_SIDE_EFFECTS.get(scenario.number, set())
    others = {n: abs(v) for n, v in zip(NAMES, scaled) if n not in intended and n not in allowed}
    assert max(others.values()) < max(strength.values()), (strength, others)
    assert max(others.values()) < 2.2, others


def test_ipg_is_close_to_physiological_and_protocol_has_32_sets(subjects) -> None:
    assert len(TABLE_VIII) == 32
    for s in subjects:
        protocol = data_collection_protocol(s)
        assert len(protocol) == 32
        d = observe(s, protocol[0][1]).phase_deviation()
        assert np.all(d < 0.8), (s.code, d)
