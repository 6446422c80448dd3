"""Dataset.from_arrays / Dataset.from_frame: the same data set from arrays and from a tidy frame,
and refusals that name the column and the row."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gaitloop.core.dataset import (
    FRAME_COLUMNS,
    FRAME_FEATURE_COLUMNS,
    SUBJECT_FRAME_COLUMNS,
    Dataset,
    DatasetError,
)
from gaitloop.core.settings import SETTING_KEYS
from gaitloop.core.synthetic import synthetic_study


@pytest.fixture(scope="module")
def study() -> Dataset:
    ds = synthetic_study(n_subjects=3, raters=2, seed=4)
    body = {s: (1.6 + 0.1 * i, 60.0 + 5 * i) for i, s in enumerate(ds.subjects())}
    return Dataset(ds.features, ds.settings, ds.ratings, ds.subject, ds.condition, ds.rater,
                   ds.physiological, body)


def _frames(ds: Dataset) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The tidy frames of ``ds``, built column by column from the documented names."""
    rows = pd.DataFrame({"subject": ds.subject, "condition": ds.condition, "rater": ds.rater})
    for k, key in enumerate(SETTING_KEYS):
        rows[key] = ds.settings[:, k]
    for j, phase in enumerate(("HS", "MS", "TO", "MSW")):
        rows[phase] = ds.ratings[:, j]
    stacked = ds.stacked()
    for c, name in enumerate(FRAME_FEATURE_COLUMNS):
        rows[name] = stacked[:, c]
    rows["notes"] = "ignored"
    subjects = pd.DataFrame(
        [[code, *ds.physiological[code], *ds.anthropometrics[code]] for code in ds.subjects()],
        columns=list(SUBJECT_FRAME_COLUMNS))
    return rows, subjects


def _same(a: Dataset, b: Dataset) -> None:
    np.testing.assert_array_equal(a.features, b.features)
    np.testing.assert_array_equal(a.settings, b.settings)
    np.testing.assert_array_equal(a.ratings, b.ratings)
    np.testing.assert_array_equal(a.subject, b.subject)
    np.testing.assert_array_equal(a.condition.astype(str), b.condition.astype(str))
    np.testing.assert_array_equal(a.rater, b.rater)
    assert a.physiological.keys() == b.physiological.keys()
    for k in a.physiological:
        np.testing.assert_array_equal(a.physiological[k], b.physiological[k])
        np.testing.assert_array_equal(a.anthropometrics[k], b.anthropometrics[k])


def test_frame_layout_names_phases_and_features():
    assert FRAME_FEATURE_COLUMNS[0] == "HS.hip_power_mean"
    assert FRAME_FEATURE_COLUMNS[-1] == "MSW.knee_torque_var"
    assert len(FRAME_FEATURE_COLUMNS) == 48 and len(set(FRAME_COLUMNS)) == len(FRAME_COLUMNS)


def test_from_arrays_accepts_stacked_features_and_settings_by_key(study):
    by_key = {k: study.settings[:, i] for i, k in enumerate(SETTING_KEYS)}
    by_key["pelvic"] = np.zeros(len(study))  # a fixed setting: ignored
    phys = {c: dict(zip(SETTING_KEYS, v, strict=True)) for c, v in study.physiological.items()}
    ds = Dataset.from_arrays(study.stacked(), by_key, study.ratings, study.subject,
                             study.condition, study.rater, phys, study.anthropometrics)
    _same(ds, study)


def test_from_frame_equals_the_arrays_and_trains_like_them(study):
    rows, subjects = _frames(study)
    ds = Dataset.from_frame(rows, subjects)
    _same(ds, study)
    # the two mappings instead of the subjects frame
    _same(Dataset.from_frame(rows, physiological=study.physiological,
                             anthropometrics=study.anthropometrics), study)


def test_a_subject_without_height_has_no_anthropometrics(study):
    rows, subjects = _frames(study)
    subjects.loc[1, "height_m"] = np.nan
    ds = Dataset.from_frame(rows, subjects)
    assert set(ds.anthropometrics) == set(study.subjects()) - {subjects.loc[1, "subject"]}
    assert ds.anthropometrics_of_rows() is None


@pytest.mark.parametrize(("column", "row", "value", "says"), [
    ("bws", 5, "heavy", "not a finite number"),
    ("MS.knee_angle_max", 7, np.nan, "not a finite number"),
    ("TO", 3, 4, "not 1, 2 or 3"),
    ("HS", 9, 2.5, "not 1, 2 or 3"),
    ("rater", 2, None, "empty"),
])
def test_from_frame_names_the_column_and_the_row(study, column, row, value, says):
    rows, subjects = _frames(study)
    rows[column] = rows[column].astype(object)
    rows.loc[row, column] = value
    with pytest.raises(DatasetError) as err:
        Dataset.from_frame(rows, subjects)
    assert err.value.field == column and err.value.row == row
    assert f"{column!r}" in str(err.value) and f"row {row}" in str(err.value)
    assert says in str(err.value)


def test_from_frame_names_a_missing_column(study):
    rows, subjects = _frames(study)
    with pytest.raises(DatasetError, match="'knee_offset'") as err:
        Dataset.from_frame(rows.drop(columns=["knee_offset"]), subjects)
    assert err.value.field == "knee_offset"
    with pytest.raises(DatasetError, match="'ipg_speed'"):
        Dataset.from_frame(rows, subjects.drop(columns=["ipg_speed"]))


def test_from_frame_refuses_a_subject_twice_and_a_missing_subject(study):
    rows, subjects = _frames(study)
    twice = pd.concat([subjects, subjects.iloc[[0]]], ignore_index=True)
    with pytest.raises(DatasetError, match="row 3") as err:
        Dataset.from_frame(rows, twice)
    assert err.value.field == "subject"
    with pytest.raises(DatasetError, match="no physiological settings"):
        Dataset.from_frame(rows, subjects.iloc[1:])


def test_a_condition_is_one_recording(study):
    rows, subjects = _frames(study)
    rows.loc[1, "HS.hip_angle_min"] += 0.01  # row 1 is the second rater of row 0's condition
    assert rows.loc[0, "condition"] == rows.loc[1, "condition"]
    with pytest.raises(DatasetError, match="row 1 has other features") as err:
        Dataset.from_frame(rows, subjects)
    assert err.value.field == "condition" and err.value.row == 1


def test_from_arrays_names_the_setting_and_the_row(study):
    settings = study.settings.copy()
    settings[4, SETTING_KEYS.index("speed")] = np.inf
    with pytest.raises(DatasetError, match="row 4") as err:
        Dataset.from_arrays(study.features, settings, study.ratings, study.subject,
                            study.condition, study.rater, study.physiological)
    assert err.value.field == "speed"
    by_key = {k: study.settings[:, i] for i, k in enumerate(SETTING_KEYS) if k != "bws"}
    with pytest.raises(DatasetError, match="bws") as err:
        Dataset.from_arrays(study.features, by_key, study.ratings, study.subject,
                            study.condition, study.rater, study.physiological)
    assert err.value.field == "bws"


def test_core_dataset_does_not_import_pandas():
    import subprocess
    import sys

    code = ("import sys, gaitloop.core.dataset, gaitloop.core.model; "
            "print('pandas' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
