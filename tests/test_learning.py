"""End to end: the model learns to pursue, with no calibration.

The model with pursuit train's default configuration, trained for 80,000
iterations (a few minutes on 2 cores) on the bundled training photographs,
then tested with the paper's protocol on the held-out photographs. The
tolerances come from measured runs (see the assertions); the behaviour is the
paper's: the velocity error falls with training, during training and on the
held-out test.
"""

import csv

import pytest

from pursuit import Controller
from pursuit.config import Config
from pursuit.protocol.evaluation import evaluate
from pursuit.textures import load_set
from pursuit.training import train

SHORT = ["training.iterations=50000", "training.snapshot_every=0", "training.checkpoint_every=20000",
         "training.threads=2"]


@pytest.mark.slow
def test_error_falls_with_training(tmp_path):
    train(Config().override(SHORT), tmp_path, progress=False)
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    first, last = rows[0], rows[-1]
    # measured, seed 0, the paper's setup at 80k (the default until finer actions and the told resets):
    # pan 22.0 -> 7.7, tilt 15.4 -> 5.6 deg/s (exploring policy; ratios 0.35, 0.36); today's default
    # learns faster: at 50k pan 24.8 -> 3.8, tilt 14.3 -> 3.1 (ratios 0.15, 0.22)
    assert float(last["mae_pan"]) < 0.4 * float(first["mae_pan"])
    assert float(last["mae_tilt"]) < 0.4 * float(first["mae_tilt"])

    textures = load_set("test")
    initial = evaluate(Controller.load(tmp_path / "initial.npz"), 30, 0, textures).mae
    trained = evaluate(Controller.load(tmp_path), 30, 0, textures).mae
    # measured, seed 0: the paper's setup at 80k 24.6 -> 6.7 pan, 17.8 -> 5.5 tilt deg/s (ratios 0.27,
    # 0.31); today's default at 50k 18.5 -> 2.5 pan, 15.1 -> 2.2 tilt (ratios 0.14, 0.15) on the host
    # that measured it, 18.5 -> 5.7 pan, 15.1 -> 2.7 tilt (0.31, 0.18) on a 2-core AMD EPYC VM: at 50k
    # a run on another CPU is another run (rounding), and its 30 sequences spread as the seeds do
    assert trained[0] < 0.4 * initial[0] and trained[1] < 0.4 * initial[1], (initial, trained)
