"""pursuit: active efficient coding of smooth pursuit (Teulière et al. 2015).

A pan-tilt camera-eye learns to pursue a moving textured plane with no
calibration: sparse coders at several scales encode pairs of successive frames,
and a natural actor-critic turns their pooled codes into eye-velocity changes,
rewarded only by how well the next frames are encoded.

The names here are the API: ``Config`` (every parameter), ``train`` and
``train_seeds``, ``Controller`` (the protocol a driver steps; ``Controller.load``
gives a trained model), ``evaluate`` (the paper's test protocol) and ``sweep``.
The layout of the rest: docs/design.md §7.
"""

from .config import Config, ConfigError
from .experiments.sweep import sweep
from .protocol.controller import Controller
from .protocol.evaluation import evaluate
from .training import train, train_seeds
from .version import __version__

__all__ = ["Config", "ConfigError", "Controller", "evaluate", "sweep", "train", "train_seeds", "__version__"]
