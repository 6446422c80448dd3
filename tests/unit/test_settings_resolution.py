"""The device-resolution rule of core.settings: what is stored vs. how far a recommendation moves."""

from __future__ import annotations

import pytest

from gaitloop.core.control import feasible_step
from gaitloop.core.protocol_designs import stepped_target
from gaitloop.core.settings import SETTINGS, SettingsError, setting, validate

BASE = {"hip_rom": 41.0, "hip_offset": 2.0, "knee_rom": 59.0, "knee_offset": 2.0, "speed": 2.0,
        "orthosis_speed": 0.6, "bws": 30.0}


def test_bws_is_stored_to_0_1_kg_and_moves_by_5_kg() -> None:
    bws = setting("bws")
    assert (bws.resolution, bws.step, bws.input_step) == (0.1, 5.0, 1.0)
    assert validate({**BASE, "bws": 27.3})["bws"] == 27.3
    assert bws.quantise(27.34) == 27.3 and bws.snap(27.34) == 25.0
    assert feasible_step("bws", 1, {**BASE, "bws": 27.3}) == 32.3
    assert feasible_step("bws", -1, {**BASE, "bws": 3.2}) is None  # 3.2 − 5 leaves the range


@pytest.mark.parametrize(("key", "value", "words"), [
    ("bws", 27.35, "0.1 kg resolution"),
    ("knee_rom", 58.0, "the 3 deg increments from 32"),
    ("speed", 1.25, "the 0.1 km/h increments from 0.5"),
    ("bws", -0.1, "outside the device range 0–85"),
])
def test_values_between_device_values_are_refused_in_words(key: str, value: float,
                                                            words: str) -> None:
    with pytest.raises(SettingsError, match=words) as err:
        validate({**BASE, key: value})
    assert err.value.field == key


def test_settings_other_than_bws_keep_table_i_increments() -> None:
    assert all(s.resolution == s.step for s in SETTINGS if s.key != "bws")


def test_protocol_moves_are_whole_steps_from_an_off_grid_ipg() -> None:
    bws = setting("bws")
    assert stepped_target(bws, 27.3, 10.5) == 37.3   # 15 % of 70 kg → two 5-kg steps
    assert stepped_target(bws, 27.3, -21.0) == 7.3
    assert stepped_target(setting("hip_rom"), 41.0, -12.0) == 29.0
