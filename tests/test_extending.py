"""The two changes of docs/extending.md, end to end: a basis rule of one's own, a 13-action set;
and a reward of one's own."""

from pathlib import Path

import numpy as np
import pytest
from agreement import TRAJECTORY, assert_agree

from pursuit import engine
from pursuit.build import check
from pursuit.config import Config, ConfigError
from pursuit.engine import sparse
from pursuit.training import Trainer

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "extending"
RULES = EXAMPLES / "rules.py"


def _gradient_by_hand(D, code, eta):
    """The paper's gradient step, as a rule of one's own (another function: no kernel)."""
    from pursuit.model.sparse import gradient_step

    return gradient_step(D, code, eta)


@pytest.mark.parametrize("threads", [1, 2])
def test_a_basis_rule_of_ones_own_runs_plain_for_that_stage_only(small_cfg, texture, capsys, monkeypatch,
                                                                 threads):
    """A rule the engine has no kernel for: the encoding stays compiled, the rule runs as
    written, G follows it, and the run says so once (once per process: reset here)."""
    monkeypatch.setattr(engine, "SAID", set())
    cfg = small_cfg.override([f"coding.basis_rule={RULES}:mod_step", f"training.threads={threads}"])
    t = Trainer(cfg, [texture])
    for _ in range(40):
        t.step()
    err = capsys.readouterr().err
    assert err.count("has no compiled kernel") == 1 and "mod_step" in err
    base = Trainer(small_cfg.override([f"training.threads={threads}"]), [texture])
    for _ in range(40):
        base.step()
    for name, coder in t.agent.coders.items():
        assert isinstance(coder, sparse.CompiledSparseCoder) and not coder.compiled_rule
        assert coder.steps == 39                                        # one per frame pair
        D = coder.D.astype(float)
        np.testing.assert_allclose(np.linalg.norm(D, axis=1), 1.0, atol=1e-6)
        np.testing.assert_allclose(coder.G, D @ D.T, atol=1e-5)
        assert np.abs(D - base.agent.coders[name].D).max() > 1e-3, name  # it learned otherwise


@pytest.mark.rounding
def test_the_fallback_computes_the_model(small_cfg, texture, monkeypatch):
    """The gradient step given as a rule of one's own (no kernel: the plain path) trains the
    run the kernel trains, to rounding (float64)."""
    import sys
    import types

    module = types.ModuleType("by_hand_rules")
    module.gradient = _gradient_by_hand
    monkeypatch.setitem(sys.modules, "by_hand_rules", module)
    cfg = small_cfg.override(["coding.precision=float64", "coding.gram_refresh=1"])
    a = Trainer(cfg, [texture])
    b = Trainer(cfg.override(["coding.basis_rule=by_hand_rules:gradient"]), [texture])
    assert not b.agent.coders["fine"].compiled_rule
    for _ in range(60):
        a.step(), b.step()
        np.testing.assert_array_equal(a.world.eye_velocity, b.world.eye_velocity)
    for name in a.agent.coders:
        assert_agree(b.agent.coders[name].D, a.agent.coders[name].D, TRAJECTORY["float64"], name)
    assert_agree(b.agent.ac.policies[0].W, a.agent.ac.policies[0].W, TRAJECTORY["float64"], "W_pan")


def test_a_13_action_set(texture, small_cfg):
    """examples/extending/thirteen_actions.toml: 13 rows of actor weights per axis, the
    compiled kernels take them (no fallback), the commands are sums of the new actions,
    and the plain model takes the same actions."""
    base = Config.from_toml(EXAMPLES / "thirteen_actions.toml")
    cfg = small_cfg.override([f"actor_critic.pan_actions={list(base.actor_critic.pan_actions)}",
                              f"actor_critic.tilt_actions={list(base.actor_critic.tilt_actions)}"])
    fast, plain = Trainer(cfg, [texture]), Trainer(cfg.override(["training.engine=plain"]), [texture])
    seen = set()
    for _ in range(60):
        fast.step(), plain.step()
        np.testing.assert_array_equal(fast.world.eye_velocity, plain.world.eye_velocity)
        seen.add(round(float(fast.world.eye_velocity[0]), 6))
    pan, tilt = fast.agent.ac.policies
    assert pan.W.shape == (13, 64) and tilt.W.shape == (13, 64)
    assert 12.0 in pan.actions and 2.0 in tilt.actions
    assert all(v % 2 == 0 for v in seen) and len(seen) > 3       # sums of the actions, clipped at +-30


def test_a_reward_of_ones_own(small_cfg, texture):
    cfg = small_cfg.override([f"actor_critic.reward={RULES}:fine_weighted_reward"])
    t = Trainer(cfg, [texture])
    window = t.world.window(t.agent.window)
    t.agent.step(window)
    _, info = t.agent.step(window)
    assert info.reward == pytest.approx(-(info.errors["coarse"] + 2 * info.errors["fine"]), rel=1e-12)


def test_bad_rules_are_one_line_errors(small_cfg, texture, tmp_path):
    with pytest.raises(ConfigError, match=r"coding.basis_rule = 'hebbian' is neither 'gradient'"):
        check(small_cfg.override(["coding.basis_rule=hebbian"]))
    with pytest.raises(ConfigError, match=r"actor_critic.reward = .*cannot import it"):
        Trainer(small_cfg.override([f"actor_critic.reward={tmp_path / 'none.py'}:r"]), [texture])
    with pytest.raises(ConfigError, match=r"coding.basis_rule = .*cannot import it.*AttributeError"):
        Trainer(small_cfg.override([f"coding.basis_rule={RULES}:no_such_rule"]), [texture])


POLICY = f"{EXAMPLES / 'policies.py'}:VanillaSoftmax"


def test_every_policy_has_the_protocols_members():
    from pursuit.engine.actor_critic import CompiledActorCritic
    from pursuit.model.policies import POLICIES, Policy
    from pursuit.model.rules import resolve

    members = [m for m in vars(Policy) if not m.startswith("_")]
    assert {"distribution", "sample", "greedy", "increment", "action_of", "update", "state_dict"} <= set(members)
    mine = resolve(POLICY, POLICIES, "actor_critic.policy")
    for cls in (*POLICIES.values(), *CompiledActorCritic.POLICIES.values(), mine):
        assert all(callable(getattr(cls, m, None)) for m in members), cls


def test_a_policy_of_ones_own_trains_resumes_and_is_tested(small_cfg, texture, tmp_path, capsys, monkeypatch):
    """examples/extending/policies.py, named with --set: the compiled engine runs it as written
    and says so once; a run resumes bit for bit; its model loads and is tested."""
    from pursuit import Controller, evaluate
    from pursuit.store import checkpoint
    from pursuit.training import train

    monkeypatch.setattr(engine, "SAID", set())
    cfg = small_cfg.override([f"actor_critic.policy={POLICY}"])
    t = Trainer(cfg, [texture])
    W0 = t.agent.ac.policies[0].W.copy()
    for _ in range(80):
        t.step()
    assert type(t.agent.ac.policies[0]).__name__ == "VanillaSoftmax"
    assert np.abs(t.agent.ac.policies[0].W - W0).max() > 0                   # it learned
    err = capsys.readouterr().err
    assert err.count("no kernels for actor_critic.policy") == 1 and "VanillaSoftmax" in err
    full = cfg.override(["training.iterations=200"])
    train(full, tmp_path / "a", progress=False, textures=[texture])
    train(cfg.override(["training.iterations=100"]), tmp_path / "b", progress=False, textures=[texture])
    train(full, tmp_path / "b", progress=False, textures=[texture])
    sa, sb = (checkpoint.load(tmp_path / r / "model.npz")["agent"]["ac"] for r in "ab")
    assert set(sa) == set(sb) and {"W_pan", "W_mean_tilt"} <= set(sa)
    for k in sa:
        np.testing.assert_array_equal(sa[k], sb[k], err_msg=k)
    r = evaluate(Controller.load(tmp_path / "b"), 2, 0, textures=[texture])
    assert np.all(np.isfinite(r.errors))
