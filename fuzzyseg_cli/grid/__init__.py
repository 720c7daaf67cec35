"""The 2½-D fuzzy possibility grid (docs/method.md §5): belief, predict, observe, update,
estimate."""

from .belief import PossibilityGrid
from .estimate import Estimate, estimate
from .observe import Observer, SensorModel
from .predict import predict
from .update import moved_enough, update

__all__ = ["PossibilityGrid", "Observer", "SensorModel", "Estimate", "estimate", "predict",
           "update", "moved_enough"]
