"""An RL baseline through the Gymnasium environment: PPO on the extrinsic reward.

    pip install -e ".[rl]"
    python examples/ppo_baseline.py --out runs/ppo              # 300,000 samples, tested every 25,000

Stable-Baselines3's PPO learns from pixels (the ``"motion"`` observation: the central
48x48 pixels of frames k-1 and k and the last two commands) what the eye velocity
``v(k+1)`` should be (continuous actions), rewarded by ``-(|v_pan - v_obj,H| +
|v_tilt - v_obj,V|)``: the calibrated reward that needs the object's true velocity, which
the paper's model does without. An upper bound of what supervision by the world buys,
not a model of the same kind.

Every ``--eval-every`` samples the greedy policy (the mean action) runs the project's
test protocol through the Controller API (:class:`pursuit.envs.PolicyController`;
200 sequences of the held-out photographs, as ``pursuit test``), and ``OUT/curve.csv``
gets the samples, the training's wall time so far (the tests not counted) and the
MAE per axis. ``OUT/ppo.zip`` is the last policy. The environment is the world
``pursuit train`` trains in (the training photographs, the paper's schedule).
Beside it, ``--aec`` (default ``pretrained``, the bundled model) runs the same test
on the active-efficient-coding model once, for the comparison (``OUT/aec.json``).
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np

try:
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
    from stable_baselines3.common.vec_env import VecNormalize
except ImportError as exc:
    raise SystemExit(f"examples/ppo_baseline.py needs the rl extra ({exc.name} is missing): "
                     "pip install -e '.[rl]'") from None

import pursuit.envs
from pursuit import Controller
from pursuit.config import Config
from pursuit.protocol.evaluation import evaluate
from pursuit.textures import load_set

PAPER = (2.6, 2.2)   # deg/s, pan / tilt, the paper's model at 1M iterations


class MotionFeatures(BaseFeaturesExtractor):
    """A small CNN on the two frames (the slip between them) beside the two commands: SB3's
    NatureCNN, built for 84x84 Atari frames, costs ~3x the time per sample on two CPU cores."""

    def __init__(self, space: gym.spaces.Dict, features: int = 128):
        super().__init__(space, features + 4)
        c, h, w = space["frames"].shape
        self.cnn = torch.nn.Sequential(
            torch.nn.Conv2d(c, 16, 5, stride=2), torch.nn.ReLU(),
            torch.nn.Conv2d(16, 32, 3, stride=2), torch.nn.ReLU(), torch.nn.Flatten())
        with torch.no_grad():
            n = self.cnn(torch.zeros(1, c, h, w)).shape[1]
        self.head = torch.nn.Sequential(torch.nn.Linear(n, features), torch.nn.ReLU())

    def forward(self, obs: dict) -> torch.Tensor:
        # SB3 has scaled the uint8 frames to [0, 1]
        return torch.cat([self.head(self.cnn(obs["frames"])), obs["commands"]], dim=1)


class ProtocolTest(BaseCallback):
    """The test protocol every ``every`` samples; the wall time of training alone is kept."""

    def __init__(self, every: int, sequences: int, out: Path, window: int, stop_at_paper: bool):
        super().__init__()
        self.every, self.sequences, self.out, self.window = every, sequences, out, window
        self.stop_at_paper = stop_at_paper
        self.textures = load_set("test")
        self.rows, self.next, self.testing = [], every, 0.0

    def _on_training_start(self) -> None:
        self.start = time.perf_counter()

    def _on_step(self) -> bool:
        if self.num_timesteps < self.next:
            return True
        self.next += self.every
        t0 = time.perf_counter()
        policy = self.model
        ctrl = pursuit.envs.PolicyController(lambda obs: policy.predict(obs, deterministic=True)[0], Config(),
                                             "continuous", self.window)
        result = evaluate(ctrl, self.sequences, seed=0, textures=self.textures)
        mae = np.abs(result.errors).mean(axis=0)
        self.testing += time.perf_counter() - t0
        train_s = time.perf_counter() - self.start - self.testing
        self.rows.append((self.num_timesteps, round(train_s, 1), round(mae[0], 3), round(mae[1], 3)))
        print(f"{self.num_timesteps:>9,} samples  {train_s:7.0f} s training  "
              f"test MAE pan {mae[0]:.2f} tilt {mae[1]:.2f} deg/s", flush=True)
        with open(self.out / "curve.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["samples", "train_seconds", "mae_pan", "mae_tilt"])
            w.writerows(self.rows)
        return not (self.stop_at_paper and mae[0] <= PAPER[0] and mae[1] <= PAPER[1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--timesteps", type=int, default=300_000, help="environment samples (default 300,000)")
    p.add_argument("--eval-every", type=int, default=25_000, help="samples between protocol tests")
    p.add_argument("--sequences", type=int, default=200, help="test sequences per protocol test")
    p.add_argument("--envs", type=int, default=4, help="environments stepped together")
    p.add_argument("--window", type=int, default=48, help="side of the observed window, px")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1, help="torch threads (2 only on an otherwise idle machine)")
    p.add_argument("--stop-at-paper", action="store_true", help="stop once the test reaches 2.6 / 2.2 deg/s")
    p.add_argument("--aec", default="pretrained",
                   help="the model to test beside it on the same sequences (default: the bundled one; 'none': not)")
    p.add_argument("--out", type=Path, default=Path("runs/ppo"))
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.aec != "none":
        aec = evaluate(Controller.load(args.aec), args.sequences, seed=0, textures=load_set("test")).summary()
        (args.out / "aec.json").write_text(json.dumps({"run": args.aec, **aec}))
        print(f"the active-efficient-coding model ({args.aec}), the same test: MAE pan {aec['mae_pan']:.2f} "
              f"tilt {aec['mae_tilt']:.2f} deg/s", flush=True)
    torch.set_num_threads(args.threads)

    env = make_vec_env(pursuit.envs.ENV_ID, n_envs=args.envs, seed=args.seed,
                       env_kwargs={"reward": "extrinsic", "action": "continuous", "observation": "motion",
                                   "motion_window": args.window})
    env = VecNormalize(env, norm_obs=False, norm_reward=True, gamma=0.5)
    # the reward of an action is immediate (it sets v(k+1), which the reward compares with the
    # object's): a short horizon; the initial spread of 0.37 of the limits (11 deg/s pan)
    model = PPO("MultiInputPolicy", env, n_steps=512, batch_size=256, n_epochs=5, gamma=0.5, gae_lambda=0.9,
                learning_rate=3e-4, seed=args.seed, verbose=0,
                policy_kwargs={"log_std_init": -1.0, "features_extractor_class": MotionFeatures,
                               "net_arch": [64, 64]})
    callback = ProtocolTest(args.eval_every, args.sequences, args.out, args.window, args.stop_at_paper)
    model.learn(args.timesteps, callback=callback)
    model.save(args.out / "ppo.zip")
    print(f"policy in {args.out / 'ppo.zip'}, curve in {args.out / 'curve.csv'}")


if __name__ == "__main__":
    gym.logger.min_level = 40
    main()
