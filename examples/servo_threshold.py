"""How the servo's jump threshold (pursuit.protocol.servo.MIN_RESPONSE) was chosen, on the training photographs.

The servo trusts a frame pair's phase correlation only if its peak is strong. This drives
the eye of a world on the test schedule (training photographs, not the held-out ones) with
random commands, and prints the peak strength of the pairs that show one scene moved (slips)
and of those across a jump (an eye reset or a new photograph), with the share of each that
the threshold rejects:

    python examples/servo_threshold.py [--pairs 4000]
"""

import argparse

import numpy as np

from pursuit.config import Config
from pursuit.protocol.evaluation import test_world
from pursuit.model.retina import central
from pursuit.protocol.servo import MIN_RESPONSE, VisualServo
from pursuit.textures import load_set


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=4000)
    args = ap.parse_args()
    cfg = Config()
    servo = VisualServo(cfg)
    world = test_world(cfg, load_set("train"), seed=1)
    commands = np.random.default_rng(2)
    slips, jumps = [], []
    previous = None
    for _ in range(args.pairs + 1):
        img = central(world.frame(), servo.window).astype(np.float64)
        if previous is not None:
            (jumps if world.jumped else slips).append(servo.slip(previous, img)[1])
        previous = img
        world.advance(commands.uniform(-25, 25, 2))
    slips, jumps = np.array(slips), np.array(jumps)
    q = (0.001, 0.01, 0.1, 0.5, 0.9)
    print(f"{len(slips)} slip pairs, {len(jumps)} jump pairs (training photographs)")
    print("peak strength quantiles " + " ".join(f"{x:g}" for x in q))
    print("  slips " + " ".join(f"{v:.3f}" for v in np.quantile(slips, q)))
    print("  jumps " + " ".join(f"{v:.3f}" for v in np.quantile(jumps, q)))
    print(f"threshold {MIN_RESPONSE}: rejects {np.mean(jumps < MIN_RESPONSE):.0%} of the jumps "
          f"and {np.mean(slips < MIN_RESPONSE):.2%} of the slips")


if __name__ == "__main__":
    main()
