"""The method as a library: one import for a researcher with their own data, plant and rater.

Everything here is :mod:`gaitloop.core` (pure numpy/cvxpy: no database, web or file I/O), so it
runs in a notebook or inside another simulator. docs/library.md walks through it:

1. data: :meth:`Dataset.from_arrays` / :meth:`Dataset.from_frame` (layout :data:`FRAME_COLUMNS`,
   subjects :data:`SUBJECT_FRAME_COLUMNS`);
2. training: :func:`train` (:func:`train_model`, then the shipped ``forward`` strategy's bundle
   with :func:`train_forward`);
3. the closed loop: a :class:`Plant` and a :class:`Rater` of one's own, a strategy
   (:class:`ForwardRecommender`, :class:`PaperRecommender`, …), :func:`run_loop`, and Table VII
   with ``table7(to_records(trials))``.
"""

from __future__ import annotations

from gaitloop.core.dataset import (
    FRAME_COLUMNS,
    FRAME_FEATURE_COLUMNS,
    FRAME_RATING_COLUMNS,
    SUBJECT_FRAME_COLUMNS,
    Dataset,
    DatasetError,
)
from gaitloop.core.features import FEATURE_NAMES, extract_features
from gaitloop.core.forward import ForwardConfig, ForwardRecommender, train_forward
from gaitloop.core.hyperparameters import Hyperparameters
from gaitloop.core.model import TrainedModel, train_model
from gaitloop.core.phases import PHASE_CODES, PHASE_WINDOWS, PHASES
from gaitloop.core.protocol import RATED_S, TRANSIENT_S, WALK_S
from gaitloop.core.recommendation import Recommendation, Recommender, StepContext
from gaitloop.core.runner import (
    HasGroundTruth,
    Plant,
    Rater,
    TrialResult,
    TrialStep,
    run_loop,
    to_records,
)
from gaitloop.core.settings import SETTING_KEYS, SETTINGS, as_array
from gaitloop.core.signals import REQUIRED_CHANNELS, Recording, channel_name
from gaitloop.core.strategies import MeanReversionRecommender, PaperRecommender, RandomRecommender
from gaitloop.core.trials import TrialRecord, table7

__all__ = [
    "FEATURE_NAMES", "FRAME_COLUMNS", "FRAME_FEATURE_COLUMNS", "FRAME_RATING_COLUMNS",
    "PHASES", "PHASE_CODES", "PHASE_WINDOWS", "RATED_S", "REQUIRED_CHANNELS", "SETTINGS",
    "SETTING_KEYS", "SUBJECT_FRAME_COLUMNS", "TRANSIENT_S", "WALK_S", "Dataset", "DatasetError",
    "ForwardConfig", "ForwardRecommender", "HasGroundTruth", "Hyperparameters",
    "MeanReversionRecommender", "PaperRecommender", "Plant", "RandomRecommender", "Rater",
    "Recommendation", "Recommender", "Recording", "StepContext", "TrainedModel", "TrialRecord",
    "TrialResult", "TrialStep", "as_array", "channel_name", "extract_features", "run_loop",
    "table7", "to_records", "train", "train_forward", "train_model",
]


def train(
    dataset: Dataset,
    hyper: Hyperparameters | None = None,
    *,
    forward: bool = True,
    members: int = 8,
    seed: int = 0,
    config: ForwardConfig | None = None,
) -> TrainedModel:
    """The model a training job stores, without a database: :func:`train_model` on every row of
    ``dataset``, then (``forward``) the ``forward`` strategy's bundle with ``members`` bootstrap
    members seeded by ``seed`` (:func:`train_forward`; ``config`` None: the shipped defaults).
    ``ForwardRecommender(model)`` (or ``PaperRecommender(model)``) is then a strategy for
    :func:`run_loop`."""
    if forward and len(dataset.subjects()) < 2:
        raise ValueError("the forward strategy resamples subjects for its ensemble: it needs "
                         "rated data of at least 2 subjects (train with forward=False)")
    model = train_model(dataset, hyper or Hyperparameters())
    if not forward:
        return model
    return train_forward(dataset, model, members=members, seed=seed, config=config)
