"""Training a model: the online loop (:mod:`.loop`), the slip sense it calibrates when it
completes (:mod:`.calibration`) and the progress a person watches (:mod:`.progress`)."""

from .loop import METRICS, Run, Trainer, TrainResult, check_finite, complete, parse_seeds, seeds, train, train_seeds

__all__ = ["METRICS", "Run", "TrainResult", "Trainer", "check_finite", "complete", "parse_seeds", "seeds",
           "train", "train_seeds"]
