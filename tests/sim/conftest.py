"""Shared fixtures of the simulator tests."""

from __future__ import annotations

import pytest

from gaitloop.core.forward import train_forward
from gaitloop.core.model import Hyperparameters, train_model
from gaitloop.sim.study import simulate_study


@pytest.fixture(scope="session")
def trained():
    """(study, dataset, model with a 3-member forward bundle) of a small seeded study."""
    study = simulate_study(3, seed=31)
    ds = study.to_dataset()
    model = train_forward(ds, train_model(ds, Hyperparameters(), threads=1), members=3, seed=1)
    return study, ds, model
