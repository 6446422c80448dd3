"""The forward-sensitivity strategy (``forward``), the one that ships.

Modules: :mod:`.model` (forward model x(s) with subject fixed effects), :mod:`.ipg` (the
subject-IPG estimator), :mod:`.posterior` (its Bayesian update from the trial's ratings),
:mod:`.adapt` (per-subject reward offsets, visited settings), :mod:`.moves` (candidate moves, the
step towards the IPG estimate), :mod:`.utility` (rewards and gains), :mod:`.config`,
:mod:`.bundle` (what is stored, :func:`train_forward`) and :mod:`.recommender`.
"""

from .bundle import BUNDLE_FORMAT, ForwardBundle, ForwardMember, train_forward
from .config import ForwardConfig
from .model import ForwardModel, fit_forward
from .moves import Candidate
from .recommender import ForwardRecommender

__all__ = [
    "BUNDLE_FORMAT",
    "Candidate",
    "ForwardBundle",
    "ForwardConfig",
    "ForwardMember",
    "ForwardModel",
    "ForwardRecommender",
    "fit_forward",
    "train_forward",
]
