"""How the jump detector's threshold ([jumps] threshold) was chosen, on the training photographs.

A model trained with ``jumps.detector = "learned"`` drives the eye on the test
schedule (a new photograph every 20 iterations) over the *training* photographs,
not the held-out ones. For each frame pair the detector's ``P(jump)`` and the total
reconstruction error ``e^C + e^F`` are recorded with what the world knows of the
pair: a new scene, the eye's reset, or neither (one scene, moved). Printed: the
error's quantiles per kind (the error alone does not tell a jump), and for each
threshold the share of each kind of pair the detector flags (the one-scene pairs also
split by the slip that moved them):

    python examples/jump_threshold.py RUN [--sequences 200]
"""

import argparse

import numpy as np

from pursuit import Controller
from pursuit.protocol.evaluation import SEQUENCE, test_world
from pursuit.model.retina import central
from pursuit.textures import load_set

KINDS = ("one scene", "new scene", "eye reset")


def stream(run: str, sequences: int, seed: int, textures: str = "train"):
    """(P(jump), errors, kinds, slips) of the model's own pursuit; kind 0 one scene, 1 a new scene, 2 an
    eye reset; slip the sum over the axes of |v_eye - v_obj| that moved the pair."""
    ctrl = Controller.load(run)
    agent = ctrl.agent
    if agent.detector is None:
        raise SystemExit(f"{run} was not trained with jumps.detector = 'learned'")
    world = test_world(agent.cfg, load_set(textures), seed)
    det = agent.detector
    probs, errors, kinds, slips = [], [], [], []
    slip = 0.0                                     # |v_eye - v_obj| (deg/s, both axes) while the pair moved
    for _ in range(sequences * SEQUENCE):
        window = central(world.frame(), agent.window)
        v, info = agent.step(window, learn=False)
        if info.errors:
            f = np.concatenate([agent.coders[n].step(agent.X[n], False)[0] for n in agent.coders])
            x = agent.normaliser.normalise(f, False)
            probs.append(det.probability(det.inputs(x, info.errors)))
            errors.append(sum(info.errors.values()))
            kinds.append(2 if world.recentred else 1 if world.jumped else 0)
            slips.append(slip)
        slip = float(np.abs(world.error).sum())     # v(k) - v_obj(k): what moves the next pair
        world.advance(v)
    return np.array(probs), np.array(errors), np.array(kinds), np.array(slips)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a run trained with jumps.detector = 'learned'")
    ap.add_argument("--sequences", type=int, default=200)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    probs, errors, kinds, slips = stream(args.run, args.sequences, args.seed)
    print(f"{len(errors)} pairs (training photographs): "
          + ", ".join(f"{np.sum(kinds == i)} {n}" for i, n in enumerate(KINDS)))
    q = (0.01, 0.1, 0.5, 0.9, 0.99)
    print("e_C + e_F quantiles " + " ".join(f"{x:g}" for x in q))
    for i, n in enumerate(KINDS):
        print(f"  {n:<10} " + " ".join(f"{v:.3f}" for v in np.quantile(errors[kinds == i], q)))
    small, large = (kinds == 0) & (slips < 5), (kinds == 0) & (slips >= 5)
    print(f"threshold  flags: {'  '.join(KINDS)}  (one scene: slip < 5 deg/s [{small.sum()}], >= 5 [{large.sum()}])")
    for threshold in (0.3, 0.5, 0.7, 0.9, 0.97):
        f = probs > threshold
        print(f"{threshold:>9g}         " + "  ".join(f"{np.mean(f[kinds == i]):9.1%}" for i in range(3))
              + f"   {np.mean(f[small]):6.1%} {np.mean(f[large]):6.1%}")


if __name__ == "__main__":
    main()
