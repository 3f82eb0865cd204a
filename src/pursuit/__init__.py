"""pursuit: active efficient coding of smooth pursuit (Teulière et al. 2015).

A pan-tilt camera-eye learns to pursue a moving textured plane with no
calibration: two sparse coders (coarse and fine) encode pairs of successive
frames, and a natural actor-critic turns their pooled codes into eye-velocity
changes, rewarded only by how well the next frames are encoded.
"""


from .config import Config, ConfigError
from .version import __version__
from .protocol.controller import Controller
from .protocol.evaluation import evaluate
from .experiments.sweep import sweep
from .training import train, train_seeds

__all__ = ["Config", "ConfigError", "Controller", "evaluate", "sweep", "train", "train_seeds", "__version__"]
