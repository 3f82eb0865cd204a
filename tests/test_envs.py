"""The Gymnasium environment (pursuit.envs)."""

import json
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import pursuit.envs  # noqa: E402,F401  (registers the environment)
from pursuit.envs import ENV_ID, SmoothPursuitEnv  # noqa: E402
from pursuit.training import Trainer  # noqa: E402


@pytest.mark.parametrize("kw", [{}, {"action": "continuous", "reward": "extrinsic", "observation": "windows"},
                                {"reward": "extrinsic", "observation": "motion"}])
def test_the_environment_passes_gymnasiums_checker_without_a_warning(small_cfg, texture, kw):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(ENV_ID, config=small_cfg, textures=[texture], **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)


def test_the_same_seed_gives_the_frames_pursuit_train_sees(small_cfg, texture):
    """reset(seed=s) is the world of a run with training.seed = s: the same commands, the same frames."""
    env = SmoothPursuitEnv(small_cfg, action="continuous", reward="extrinsic", textures=[texture])
    obs, _ = env.reset(seed=5)
    world = Trainer(small_cfg.override(["training.seed=5"]), textures=[texture]).world
    commands = np.random.default_rng(0).uniform(-1, 1, (30, 2))
    for a in commands:
        np.testing.assert_array_equal(obs, world.frame())
        obs, reward, terminated, truncated, info = env.step(a.astype(np.float32))
        world.advance(a.astype(np.float32) * env.limits)
        assert reward == pytest.approx(-np.abs(world.error).sum())
        np.testing.assert_array_equal(info["eye_velocity"], world.eye_velocity)
        np.testing.assert_array_equal(info["object_velocity"], world.obj_velocity)
        assert info["jumped"] == world.jumped and not terminated and not truncated


def test_discrete_actions_are_eq9_increments(small_cfg, texture):
    env = SmoothPursuitEnv(small_cfg, reward="extrinsic", textures=[texture])
    env.reset(seed=0)
    acts = small_cfg.actor_critic.pan_actions                  # -32 ... 32 deg/s
    v = []
    for a in ([7, 4], [6, 4], [7, 4], [0, 4], [8, 4]):
        v.append(env.step(np.array(a))[4]["eye_velocity"][0])
    # v(k+1) = v(k-1) + a(k): each step adds to the command of two steps back, clipped at 30 deg/s
    assert v == [acts[7], acts[6], 30.0, acts[6] + acts[0], 30.0]            # 16, 8, 32 -> 30, -24, 62 -> 30
    with pytest.raises(ValueError, match="is not in"):
        env.step(np.array([9, 0]))


def test_the_coding_reward_is_eq5_and_reset_with_a_seed_repeats_it(small_cfg, texture):
    env = SmoothPursuitEnv(small_cfg, textures=[texture], episode_steps=5)
    runs = []
    for _ in range(2):
        env.reset(seed=1)
        out = [env.step(np.array([4, 4])) for _ in range(5)]
        runs.append([r for _, r, *_ in out])
        _, reward, _, truncated, info = out[-1]
        assert truncated and reward == pytest.approx(-sum(info["coding_errors"].values()))
    assert runs[0] == runs[1] and all(r < 0 for r in runs[0])
    env.reset()                                  # no seed: the same world goes on
    assert env.world.k == 5


def test_vector_environments_step_together(small_cfg, texture):
    envs = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync",
                        config=small_cfg, textures=[texture], reward="extrinsic", episode_steps=3)
    obs, info = envs.reset(seed=[0, 1])
    assert obs.shape == (2, 240, 320) and not np.array_equal(info["object_velocity"][0], info["object_velocity"][1])
    for _ in range(4):
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert reward.shape == (2,) and info["eye_velocity"].shape == (2, 2)
    envs.close()


def test_bad_arguments_are_one_line_errors(small_cfg, texture):
    with pytest.raises(ValueError, match="reward = 'money'"):
        SmoothPursuitEnv(small_cfg, reward="money", textures=[texture])
    with pytest.raises(ValueError, match="episode_steps = 0"):
        SmoothPursuitEnv(small_cfg, episode_steps=0, textures=[texture])
    with pytest.raises(RuntimeError, match="reset"):
        SmoothPursuitEnv(small_cfg, textures=[texture]).step(np.array([4, 4]))
    env = SmoothPursuitEnv(small_cfg, action="continuous", textures=[texture], render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not finite"):
        env.step(np.array([np.nan, 0.0]))
    assert env.render().shape == (240, 320, 3)


@pytest.mark.parametrize("reward", ["extrinsic", "coding"])
def test_the_motion_observation_is_what_a_policy_controller_builds_from_full_frames(small_cfg, texture, reward):
    """The env renders only the central window for "motion"; a PolicyController driven by the full
    frames of the same world (the test protocol's way) sees the same observations, and its
    commands move the world as the env's actions do."""
    env = SmoothPursuitEnv(small_cfg, action="continuous", reward=reward, observation="motion",
                           textures=[texture], motion_window=40)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    world = Trainer(small_cfg.override(["training.seed=3"]), textures=[texture]).world
    actions = np.random.default_rng(1).uniform(-1, 1, (25, 2)).astype(np.float32)
    seen = []

    def policy(o):
        seen.append(o)
        return actions[len(seen) - 1]

    ctrl = pursuit.envs.PolicyController(policy, small_cfg, "continuous", motion_window=40)
    for a in actions:
        v = ctrl.step(world.frame())
        np.testing.assert_array_equal(seen[-1]["frames"], obs["frames"])
        np.testing.assert_array_equal(seen[-1]["commands"], obs["commands"])
        obs, _, _, _, info = env.step(a)
        world.advance(v)
        np.testing.assert_array_equal(info["eye_velocity"], world.eye_velocity)
    assert obs["frames"].dtype == np.uint8 and obs["commands"].shape == (4,)


def test_the_ppo_baseline_example_learns_and_tests_through_the_protocol(tmp_path):
    """examples/ppo_baseline.py end to end at a toy length (needs the [rl] extra: skipped without it)."""
    pytest.importorskip("stable_baselines3")
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).parents[1] / "examples" / "ppo_baseline.py"
    out = subprocess.run([sys.executable, str(script), "--timesteps", "1024", "--eval-every", "512",
                          "--sequences", "3", "--envs", "2", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = (tmp_path / "curve.csv").read_text().splitlines()
    assert rows[0] == "samples,train_seconds,mae_pan,mae_tilt" and len(rows) == 3
    assert (tmp_path / "ppo.zip").is_file()
    assert json.loads((tmp_path / "aec.json").read_text())["run"] == "pretrained"   # the bundled model beside it
