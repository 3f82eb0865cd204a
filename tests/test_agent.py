import numpy as np
import pytest

from pursuit.engine.features import CompiledNormaliser as FeatureNormaliser
from pursuit.model.features import FeatureNormaliser as PlainNormaliser


def _numpy_zscore(f_stream, rate, scale):
    m1 = np.zeros(f_stream.shape[1])
    m2 = np.zeros(f_stream.shape[1])
    for t, f in enumerate(f_stream, 1):
        m1 += rate * (f - m1)
        m2 += rate * (f * f - m2)
    corr = 1.0 - (1.0 - rate) ** t
    mean = m1 / corr
    var = np.maximum(m2 / corr - mean * mean, 0.0)
    return (f - mean) * (scale / np.sqrt(var + 1e-12)), m1, m2


@pytest.mark.rounding
@pytest.mark.parametrize("Normaliser", [FeatureNormaliser, PlainNormaliser])
def test_normaliser_equals_the_numpy_formula(Normaliser):
    """The compiled z-score and the model's, against the formula written out."""
    rng = np.random.default_rng(0)
    stream = rng.random((300, 12)) * np.linspace(0.01, 1.0, 12)
    norm = Normaliser(12, 0.01, True)
    for f in stream:
        x = norm.normalise(f, update=True)
    ref, m1, m2 = _numpy_zscore(stream, 0.01, 1 / np.sqrt(12))
    # bit equality across two paths: the same IEEE operations (+ - * / sqrt, each correctly
    # rounded on any CPU) in the same order, elementwise, in code without fast-math (no FMA
    # contraction, no reordering)
    np.testing.assert_array_equal(x, ref)
    np.testing.assert_array_equal(norm.m1, m1)
    np.testing.assert_array_equal(norm.m2, m2)
    before = norm.m1.copy()
    norm.normalise(stream[0], update=False)    # test mode without adaptation
    np.testing.assert_array_equal(norm.m1, before)


def test_first_call_and_disabled_normaliser():
    norm = FeatureNormaliser(3, 0.01, True)
    assert np.all(norm.normalise(np.ones(3), update=False) == 0)   # nothing seen yet
    off = FeatureNormaliser(3, 0.01, False)
    f = np.array([1.0, 2.0, 3.0])
    assert off.normalise(f, update=True, track_prior=True) is f


def test_prior_is_the_long_memory_and_reset_restores_it():
    """The slow moments average many scenes; restore_prior makes them current, whatever
    scene the fast moments last adapted to."""
    rng = np.random.default_rng(1)
    norm = FeatureNormaliser(4, 0.05, True, prior_rate=1e-3)
    scenes = [np.array([1.0, 2.0, 3.0, 4.0]), np.array([3.0, 2.0, 1.0, 0.0])]
    for k in range(20000):
        f = scenes[(k // 200) % 2] + 0.1 * rng.standard_normal(4)
        norm.normalise(f, update=True, track_prior=True)
    np.testing.assert_allclose(norm.m1 / (1 - 0.95 ** norm.t), scenes[1], atol=0.05)   # fast: the last scene
    norm.restore_prior()
    np.testing.assert_allclose(norm.m1, [2.0, 2.0, 2.0, 2.0], atol=0.25)              # slow: both scenes
    x = norm.normalise(scenes[0], update=False)
    assert np.all(np.isfinite(x))
    s = norm.state_dict()
    other = FeatureNormaliser(4, 0.05, True, prior_rate=1e-3)
    other.load_state_dict(s)
    np.testing.assert_array_equal(other.normalise(scenes[0], update=False), x)


def test_old_checkpoints_without_prior_load():
    norm = FeatureNormaliser(2, 0.01, True)
    norm.load_state_dict({"t": 5, "m1": [0.1, 0.2], "m2": [0.02, 0.05]})
    m1 = norm.m1.copy()
    norm.restore_prior()                        # nothing tracked: keeps the trained moments
    np.testing.assert_array_equal(norm.m1, m1)
    assert norm.t == 5


def _assert_two_step_credit(agent_cls, texture, steps=9):
    """Each actor-critic update pairs the action of step k-2 (its features, action, probabilities)
    with the reward and features of step k (Fig. 4, eq. 9): the eye moved by a(k-2) between
    frames k-1 and k, the pair r(k) scores."""
    from pursuit.config import Config

    cfg = Config().override(["coding.coarse.n_bases=16", "coding.fine.n_bases=16", 'coding.scales="coarse+fine"'])
    agent = agent_cls(cfg, 0)
    seen, updates = [], []
    act = agent.act

    def recording_act(x, learn, hold):
        actions = act(x, learn, hold)
        seen.append((x.copy(), actions))
        return actions

    agent.act = recording_act
    agent.ac.update = lambda x, a, pi, r, x_next: updates.append((x.copy(), tuple(a), r, x_next.copy()))
    rng = np.random.default_rng(2)
    rewards = []
    for _ in range(steps):
        r0, c0 = rng.integers(0, 300, 2)
        _, info = agent.step(texture[r0:r0 + 96, c0:c0 + 96].copy(), learn=True)
        rewards.append(info.reward)
    assert rewards[0] is None and len(seen) == steps - 1        # step 0 only primes the patches
    assert len(updates) == steps - 3                           # the first update comes at step 3
    for i, (x_old, a_old, r, x_next) in enumerate(updates):    # update i is made at step i + 3
        np.testing.assert_array_equal(x_old, seen[i][0])       # x(k-2): the features step i + 1 acted on
        assert a_old == seen[i][1]
        assert r == rewards[i + 3]                             # r(k)
        np.testing.assert_array_equal(x_next, seen[i + 2][0])  # x(k)


@pytest.mark.parametrize("engine", ["plain", "compiled"])
def test_each_reward_is_credited_to_the_action_two_steps_back(texture, engine):
    from pursuit.engine.agent import CompiledAgent
    from pursuit.model.agent import Agent

    _assert_two_step_credit(Agent if engine == "plain" else CompiledAgent, texture)


def test_a_one_step_delay_fails_the_credit_check(texture):
    """The check above can fail: an agent that credits the action of step k-1 instead (as
    often, so only the pairing is wrong)."""
    from pursuit.model.agent import Agent

    class OneStepLate(Agent):
        def credit(self, reward, x):
            if len(self.pending) == 2:
                x_old, a_old, pi_old = self.pending[-1]
                self.ac.update(x_old, a_old, pi_old, reward, x)

    with pytest.raises(AssertionError):
        _assert_two_step_credit(OneStepLate, texture)


@pytest.mark.parametrize("engine", ["plain", "compiled"])
def test_the_bases_learn_on_every_learn_every_th_training_step(texture, engine):
    """``coding.learn_every = 2``: a basis step on the first coded pair, none on the next, and
    so on; test-mode steps neither learn nor count; the count survives a state round trip."""
    from pursuit.config import Config
    from pursuit.engine.agent import CompiledAgent
    from pursuit.model.agent import Agent

    cfg = Config().override(["coding.coarse.n_bases=16", "coding.fine.n_bases=16", 'coding.scales="coarse+fine"',
                             "coding.learn_every=2"])
    Cls = Agent if engine == "plain" else CompiledAgent
    agent = Cls(cfg, 0)
    rng = np.random.default_rng(3)

    def window():
        r0, c0 = rng.integers(0, 300, 2)
        return texture[r0:r0 + 96, c0:c0 + 96].copy()

    def moved(learn=True):
        before = {n: c.D.copy() for n, c in agent.coders.items()}
        agent.step(window(), learn=learn)
        return [not np.array_equal(before[n], c.D) for n, c in agent.coders.items()]

    agent.step(window())                                  # primes p(k-1): nothing coded
    assert [moved() for _ in range(5)] == [[True, True], [False, False]] * 2 + [[True, True]]
    assert moved(learn=False) == [False, False]            # a test step: no step, not counted
    twin = Cls(cfg, 1)
    twin.load_state_dict(agent.state_dict())
    agent = twin
    assert moved() == [False, False] and moved() == [True, True]
