"""End to end: the model learns to pursue, with no calibration, on an easy setting.

Easy: horizontal motion only (|v_H| <= 12 deg/s, v_V = 0), 5 actions per axis,
64 bases per scale, 4 training textures, 30,000 iterations (about a minute and
a half on 2 cores). The tolerances were set from measured runs; the behaviour
tested is the paper's: the velocity error falls with training, on the training
schedule and on the held-out test protocol.
"""

import csv

import numpy as np
import pytest

from pursuit import Controller
from pursuit.config import Config
from pursuit.evaluation import evaluate
from pursuit.textures import load_set
from pursuit.training import train

EASY = ["coding.coarse.n_bases=64", "coding.fine.n_bases=64", "world.max_tilt_speed=0.0",
        "world.max_pan_speed=12.0", "actor_critic.pan_actions=[-8.0, -4.0, 0.0, 4.0, 8.0]",
        "actor_critic.tilt_actions=[-4.0, 0.0, 4.0]", "training.iterations=30000",
        "training.snapshot_every=0", "training.checkpoint_every=10000"]


@pytest.mark.slow
def test_error_falls_on_an_easy_setting(tmp_path):
    cfg = Config().override(EASY)
    train(cfg, tmp_path, progress=False, textures=load_set("train")[:4])
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    first, last = rows[0], rows[-1]
    assert float(last["mae_pan"]) < 0.6 * float(first["mae_pan"])

    textures = load_set("test")
    initial = evaluate(Controller.load(tmp_path / "initial.npz"), 30, 0, textures).mae
    trained = evaluate(Controller.load(tmp_path), 30, 0, textures).mae
    assert trained[0] < 0.6 * initial[0], (initial, trained)
