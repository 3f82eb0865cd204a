"""[schedule]: the rates annealed from schedule.start (pursuit.model.schedule)."""

import numpy as np
import pytest

from pursuit.build import build_agent
from pursuit.config import Config, ConfigError
from pursuit.model import schedule
from pursuit.store import checkpoint
from pursuit.training import Trainer, train


def test_the_factor_is_one_until_start_then_falls_as_a_power_of_the_iteration_to_its_floor():
    cfg = Config().override(["schedule.start=1000", "schedule.power=1", "schedule.floor=0.25"])
    assert [schedule.factor(cfg, k) for k in (0, 999, 1000, 1099)] == [1.0, 1.0, 1.0, 1.0]
    assert schedule.factor(cfg, 2000) == 0.5
    assert schedule.factor(cfg, 2099) == 0.5                  # held for a block of iterations
    assert schedule.factor(cfg, 2100) == pytest.approx(1000 / 2100)
    assert schedule.factor(cfg, 10**6) == 0.25
    gentle = cfg.override(["schedule.power=0.5"])
    assert schedule.factor(gentle, 4000) == pytest.approx(0.5)
    assert schedule.factor(Config.from_toml("paper"), 10**6) == 1.0      # the paper's constant rates
    assert schedule.factor(Config(), 50_000) == 1.0 and schedule.factor(Config(), 10**6) == 0.25   # the default


def test_an_unknown_rate_is_refused_by_name():
    with pytest.raises(ConfigError, match="schedule.rates .* names temperature"):
        Config().override(["schedule.rates=bases+temperature"])


@pytest.mark.parametrize("engine", ["compiled", "plain"])
@pytest.mark.parametrize("policy", ["softmax", "softmax_gaussian"])
def test_anneal_sets_the_named_rates_of_either_engine_and_leaves_the_config_alone(engine, policy):
    cfg = Config().override([f"training.engine={engine}", f"actor_critic.policy={policy}",
                             "schedule.start=10", "schedule.rates=bases+actor+critic+exploration"])
    agent = build_agent(cfg, np.random.SeedSequence(0), 1)
    schedule.anneal(agent, cfg, 0.5)
    ac = cfg.actor_critic
    for name, coder in agent.coders.items():
        assert coder.cfg.eta == getattr(cfg.coding, name).eta * 0.5 == 0.25
        assert coder.cfg.n_patches == getattr(cfg.coding, name).n_patches
    assert agent.ac.cfg.alpha_p == ac.alpha_p * 0.5 and agent.ac.cfg.alpha_n == ac.alpha_n * 0.5
    assert agent.ac.cfg.cacla_rate == ac.cacla_rate * 0.5 and agent.ac.cfg.alpha_v == ac.alpha_v * 0.5
    assert [getattr(p, "choice", p).T for p in agent.ac.policies] == [ac.temperature * 0.5] * 2
    assert (cfg.coding.fine.eta, ac.alpha_p, ac.alpha_v, ac.temperature) == (0.5, 0.2, 0.4, 1.0)
    only_bases = cfg.override(["schedule.rates=bases"])
    schedule.anneal(agent, only_bases, 0.25)
    assert agent.coders["fine"].cfg.eta == 0.125
    assert agent.ac.cfg.alpha_p == ac.alpha_p * 0.5           # not named: left as it was


def _arrays(trainer):
    a = trainer.agent
    return [c.D for c in a.coders.values()] + [a.ac.v] + [p.W for p in a.ac.policies]


@pytest.mark.rounding
def test_a_schedule_changes_the_run_only_from_its_start(small_cfg, texture):
    plain = Trainer(small_cfg, [texture])
    annealed = Trainer(small_cfg.override(["schedule.start=100", "schedule.floor=0.5"]), [texture])
    for _ in range(100):
        plain.step(), annealed.step()
    for x, y in zip(_arrays(plain), _arrays(annealed)):
        np.testing.assert_array_equal(x, y)
    for _ in range(150):
        plain.step(), annealed.step()
    assert annealed.agent.coders["fine"].cfg.eta == 0.5 * small_cfg.coding.fine.eta     # 100/200 at k = 249
    assert annealed.agent.ac.cfg.alpha_p == 0.5 * small_cfg.actor_critic.alpha_p
    assert plain.agent.coders["fine"].cfg.eta == small_cfg.coding.fine.eta
    assert all(not np.array_equal(x, y) for x, y in zip(_arrays(plain), _arrays(annealed)))
    saved = Config.from_dict(annealed.state_dict()["config"])
    assert saved.coding.fine.eta == small_cfg.coding.fine.eta and saved.schedule.start == 100


@pytest.mark.rounding
def test_a_run_resumed_inside_a_block_sets_the_rates_it_had(small_cfg, texture, tmp_path):
    cfg = small_cfg.override(["schedule.start=100", "schedule.power=0.5"])
    full = cfg.override(["training.iterations=300"])
    train(full, tmp_path / "a", progress=False, textures=[texture])
    train(cfg.override(["training.iterations=170"]), tmp_path / "b", progress=False, textures=[texture])
    res = train(full, tmp_path / "b", progress=False, textures=[texture])
    assert res.resumed_from == 170
    sa, sb = (checkpoint.load(tmp_path / d / "model.npz")["agent"] for d in "ab")
    for name in sa["coders"]:
        np.testing.assert_array_equal(sa["coders"][name]["D"], sb["coders"][name]["D"], err_msg=name)
    for key in ("v", "W_pan", "W_tilt"):
        np.testing.assert_array_equal(sa["ac"][key], sb["ac"][key], err_msg=key)
