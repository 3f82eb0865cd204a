import numpy as np
import pytest

from pursuit.config import ActorCriticConfig
from pursuit.engine.actor_critic import CompiledActorCritic as NaturalActorCritic
from pursuit.engine.actor_critic import CompiledPolicy as SoftmaxPolicy
from pursuit.model.actor_critic import average_rate
from pursuit.model.policies import SoftmaxPolicy as PlainPolicy
from pursuit.model.policies import policy_update as policy_update_reference
from pursuit.model.policies import softmax


def config(**kw) -> ActorCriticConfig:
    """The actor-critic's settings with the paper's softmax unless ``kw`` names another policy
    (``pursuit train``'s default is the softmax with a Gaussian residual)."""
    return ActorCriticConfig(**{"policy": "softmax", **kw})


def test_softmax_is_stable_and_normalised():
    p = softmax(np.array([1000.0, 1000.0, -1000.0]))
    np.testing.assert_allclose(p, [0.5, 0.5, 0.0])


@pytest.mark.rounding
def test_update_against_hand_computation():
    """One step of Algorithm 3 with 2 features and 2 actions, written out by hand."""
    cfg = config(pan_actions=(-1.0, 1.0), tilt_actions=(-1.0, 1.0), actor_init=0.0, critic_init=0.0,
                 alpha_p=0.4)                 # the paper's step, as written out below
    ac = NaturalActorCritic(2, cfg, np.random.default_rng(0))
    ac.v[:] = [0.5, -0.25]
    ac.J = 0.1
    pan, tilt = ac.policies
    pan.W[:] = [[0.2, 0.0], [0.0, -0.2]]
    pan.w[:] = [[0.1, 0.0], [0.0, 0.1]]
    x, x_next, r = np.array([1.0, 2.0]), np.array([0.5, 0.0]), -0.3
    pi = pan.probabilities(x)
    z = np.array([0.2, -0.4])
    np.testing.assert_allclose(pi, np.exp(z) / np.exp(z).sum())

    delta = ac.update(x, (0, 1), [pi, tilt.probabilities(x)], r, x_next)

    J = 0.99 * 0.1 + 0.01 * -0.3                                   # 0.096
    v_x, v_xn = 0.5 * 1 - 0.25 * 2, 0.5 * 0.5                      # 0.0, 0.25
    d = r - J + 0.3 * v_xn - v_x
    assert ac.J == pytest.approx(J)
    assert delta == pytest.approx(d)
    np.testing.assert_allclose(ac.v, [0.5 + 0.4 * d * 1.0, -0.25 + 0.4 * d * 2.0])
    psi = np.outer(np.array([1.0, 0.0]) - pi, x)                   # action 0, T = 1
    w_old = np.array([[0.1, 0.0], [0.0, 0.1]])
    w = w_old + 0.4 * (d * psi - psi * np.sum(psi * w_old))
    np.testing.assert_allclose(pan.w, w)
    np.testing.assert_allclose(pan.W, np.array([[0.2, 0.0], [0.0, -0.2]]) * (1 - 0.4 * 0.01) + 0.4 * w)


def test_temperature_scales_compatible_features():
    cfg = config(temperature=2.0, actor_init=0.0, alpha_p=0.0)
    pol = SoftmaxPolicy((0.0, 1.0), 1, cfg, np.random.default_rng(0))
    x = np.array([1.0])
    pi = pol.probabilities(x)
    pol.update(x, 1, pi, 1.0, cfg)
    np.testing.assert_allclose(pol.w, 0.4 * np.outer((np.array([0, 1]) - pi) / 2.0, x))


def test_greedy_is_argmax():
    cfg = config()
    pol = SoftmaxPolicy(cfg.pan_actions, 3, cfg, np.random.default_rng(1))
    x = np.array([0.3, -1.0, 2.0])
    assert pol.greedy(x) == int(np.argmax(pol.W @ x))


def test_learns_a_contextual_bandit():
    """With x' = 0 and gamma = 0 the critic-actor pair learns which action pays in which context."""
    cfg = config(gamma=0.0, pan_actions=(0.0, 1.0), tilt_actions=(0.0, 1.0))
    ac = NaturalActorCritic(2, cfg, np.random.default_rng(2))
    rng = np.random.default_rng(3)
    for _ in range(3000):
        ctx = int(rng.integers(2))
        x = np.eye(2)[ctx]
        probs = [p.probabilities(x) for p in ac.policies]
        acts = [int(rng.choice(2, p=pi)) for pi in probs]
        r = float(acts[0] == ctx) - 0.5 * float(acts[1] == 1)
        ac.update(x, acts, probs, r, np.zeros(2))
    pan, tilt = ac.policies
    assert pan.greedy(np.eye(2)[0]) == 0 and pan.greedy(np.eye(2)[1]) == 1
    assert tilt.greedy(np.eye(2)[0]) == 0 and tilt.greedy(np.eye(2)[1]) == 0


@pytest.mark.rounding
def test_policy_kernel_equals_reference():
    cfg = config(temperature=0.7)
    rng = np.random.default_rng(4)
    pol = SoftmaxPolicy(cfg.pan_actions, 576, cfg, rng)
    pol.w[:] = rng.normal(size=pol.w.shape)
    W, w, W_mean = pol.W.copy(), pol.w.copy(), pol.W.copy()
    for _ in range(5):
        x = rng.normal(size=576) / 24
        pi = pol.probabilities(x)
        a, delta = int(rng.integers(9)), float(rng.normal())
        pol.update(x, a, pi, delta, cfg, 0.3)
        policy_update_reference(W, w, W_mean, x, a, pi, delta, cfg, 0.3)
    np.testing.assert_allclose(pol.w, w, atol=1e-12)
    np.testing.assert_allclose(pol.W, W, atol=1e-12)
    np.testing.assert_allclose(pol.W_mean, W_mean, atol=1e-12)
    assert not np.allclose(pol.W_mean, pol.W)


def test_average_rate_memory():
    assert average_rate(2e-5, 1) == 1.0 and average_rate(2e-5, 10) == 1.0
    assert average_rate(2e-5, 1000) == pytest.approx(0.01)          # a tenth of the run so far
    assert average_rate(2e-5, 10**6) == 2e-5                         # then the configured memory
    assert average_rate(0.0, 10**6) == 1.0                           # off: the current weights


@pytest.mark.parametrize("axis", [0, 1])
def test_greedy_policy_uses_the_averaged_weights(axis):
    """The running mean follows W with the configured memory, and greedy reads it, not W
    (pan and tilt alike: both policies learn from every transition)."""
    cfg = config(policy_average_rate=0.1, pan_actions=(0.0, 1.0), tilt_actions=(0.0, 1.0))
    ac = NaturalActorCritic(2, cfg, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    trail = []
    for _ in range(300):
        x = rng.normal(size=2)
        probs = [p.probabilities(x) for p in ac.policies]
        ac.update(x, (int(rng.integers(2)), int(rng.integers(2))), probs, float(rng.normal()), rng.normal(size=2))
        trail.append(ac.policies[axis].W.copy())
    policy = ac.policies[axis]
    expect = trail[0]
    for k, W in enumerate(trail[1:], start=2):
        expect = expect + average_rate(0.1, k) * (W - expect)
    np.testing.assert_allclose(policy.W_mean, expect, atol=1e-12)
    assert np.abs(policy.W_mean - policy.W).max() > 1e-3          # the average lags the weights
    policy.W_mean[:] = [[1.0, 0.0], [0.0, 1.0]]
    policy.W[:] = [[0.0, 1.0], [1.0, 0.0]]
    assert policy.greedy(np.array([1.0, 0.0])) == 0

    # rate 0: the greedy policy reads the current weights, all along (not only at the start,
    # where the average and the weights are equal anyway)
    off = NaturalActorCritic(2, config(policy_average_rate=0.0), np.random.default_rng(0))
    start = off.policies[axis].W.copy()
    for _ in range(50):
        x = rng.normal(size=2)
        off.update(x, (1, 2), [p.probabilities(x) for p in off.policies], float(rng.normal()), rng.normal(size=2))
    assert np.abs(off.policies[axis].W - start).max() > 1e-3
    np.testing.assert_array_equal(off.policies[axis].W_mean, off.policies[axis].W)


def test_state_without_averaged_weights_loads():
    """A model saved before the averaged weights existed tests with its weights W."""
    ac = NaturalActorCritic(3, config(), np.random.default_rng(0))
    s = {k: v for k, v in ac.state_dict().items() if not k.startswith("W_mean") and k != "updates"}
    s["W_pan"], s["W_tilt"] = s["W_pan"] + 1.0, s["W_tilt"] - 1.0
    other = NaturalActorCritic(3, config(), np.random.default_rng(1))
    other.load_state_dict(s)
    np.testing.assert_array_equal(other.policies[0].W_mean, s["W_pan"])
    np.testing.assert_array_equal(other.policies[1].W_mean, s["W_tilt"])
    assert other.updates == 0


@pytest.mark.parametrize("Policy", [SoftmaxPolicy, PlainPolicy])
def test_sample_follows_the_probabilities(Policy):
    rng = np.random.default_rng(5)
    pi = np.array([0.1, 0.0, 0.6, 0.3])
    policy = Policy([0.0, 1.0, 2.0, 3.0], 2, config(), np.random.default_rng(0))
    counts = np.bincount([policy.sample(pi, rng) for _ in range(20000)], minlength=4) / 20000
    np.testing.assert_allclose(counts, pi, atol=0.015)
    assert counts[1] == 0


@pytest.mark.rounding
def test_rows_dot_sums_each_row_in_order_four_rows_at_a_time():
    """``_rows_dot`` keeps the order of each row's sum: the same bits as one row at a time.
    Both sides are strict IEEE (no fast-math, no fused multiply-add), so the equality is
    exact on any CPU; the row counts take the kernel's groups of four and its remainder."""
    from pursuit.engine.actor_critic import _rows_dot

    rng = np.random.default_rng(11)
    for rows in (1, 3, 4, 5, 8, 13):
        W, x = rng.normal(size=(rows, 37)), rng.normal(size=37)
        z = np.empty(rows)
        _rows_dot(W, x, z)
        expected = []
        for b in range(rows):
            s = 0.0
            for j in range(37):
                s += float(W[b, j]) * float(x[j])
            expected.append(s)
        assert z.tolist() == expected


@pytest.mark.rounding
def test_compiled_softmax_and_sampling_equal_the_numpy_versions():
    from pursuit.engine.actor_critic import _inverse_cdf, _softmax_kernel
    from pursuit.model.policies import inverse_cdf as sample_reference

    rng = np.random.default_rng(6)
    for _ in range(50):
        W, x, T = rng.normal(size=(9, 576)), rng.normal(size=576) / 24, float(rng.uniform(0.2, 3))
        np.testing.assert_allclose(_softmax_kernel(W, x, T), softmax(W @ x / T), rtol=1e-12)
        pi = _softmax_kernel(W, x, T)
        for u in (0.0, 0.999999, *rng.random(20)):
            assert _inverse_cdf(pi, u) == sample_reference(pi, u)
    pi = np.array([0.0, 0.5, 0.0, 0.5])
    assert [_inverse_cdf(pi, u) for u in (0.0, 0.49, 0.5, 0.99)] == [1, 1, 3, 3]


@pytest.mark.rounding
def test_compiled_actor_critic_equals_the_model():
    """CompiledActorCritic (kernels, psi never formed) against the model's Algorithm 3 with psi
    formed, from the same draws over 50 transitions: the same critic, J, weights and averages
    to 1e-12 (sums in other orders), and the same samples for the same uniforms."""
    from pursuit.model.actor_critic import NaturalActorCritic as PlainActorCritic

    cfg = config(policy_average_rate=0.05)
    fast = NaturalActorCritic(40, cfg, np.random.default_rng(3))
    plain = PlainActorCritic(40, cfg, np.random.default_rng(3))
    rng = np.random.default_rng(4)
    for _ in range(50):
        x, x_next = rng.normal(size=40) / 6, rng.normal(size=40) / 6
        probs_f = [p.probabilities(x) for p in fast.policies]
        probs_p = [p.probabilities(x) for p in plain.policies]
        for a, b in zip(probs_f, probs_p):
            np.testing.assert_allclose(a, b, rtol=1e-12)
        u = rng.random()
        actions = tuple(p.sample(pi, np.random.default_rng(int(u * 1e9))) for p, pi in zip(fast.policies, probs_f))
        assert actions == tuple(p.sample(pi, np.random.default_rng(int(u * 1e9)))
                                for p, pi in zip(plain.policies, probs_p))
        r = float(rng.normal())
        assert fast.update(x, actions, probs_f, r, x_next) == pytest.approx(
            plain.update(x, actions, probs_p, r, x_next), rel=1e-12, abs=1e-15)
    assert fast.J == pytest.approx(plain.J, rel=1e-12)
    np.testing.assert_allclose(fast.v, plain.v, rtol=0, atol=1e-12)
    for pf, pp in zip(fast.policies, plain.policies):          # pan and tilt
        for name in ("W", "w", "W_mean"):
            np.testing.assert_allclose(getattr(pf, name), getattr(pp, name), rtol=0, atol=1e-12, err_msg=name)


# ------------------------------------------------------------------ Gaussian policy
GAUSS = dict(policy="gaussian", gaussian_rule="natural", sigma_init=4.0, sigma_min=0.5, sigma_max=16.0,
             gaussian_decay=0.01)


@pytest.mark.rounding
def test_gaussian_update_against_hand_computation():
    """One natural-gradient step of the Gaussian policy with 2 features, written out by hand."""
    from pursuit.model.policies import GaussianPolicy

    cfg = config(**GAUSS, actor_init=0.0, alpha_p=0.4)     # the step written out below
    pol = GaussianPolicy((-8.0, 8.0), 2, cfg, np.random.default_rng(0))
    pol.W[:] = pol.W_mean[:] = [[2.0, -1.0]]
    pol.w[:] = [0.1, 0.2, -0.3]
    x = np.array([1.0, 0.5])
    mu, sigma = pol.distribution(x)
    assert (mu, sigma) == pytest.approx((1.5, 4.0))
    a, delta = 3.5, 0.25
    pol.update(x, a, np.array([mu, sigma]), delta, cfg, mean_rate=0.5)

    eps = (3.5 - 1.5) / 4.0
    g = (eps ** 2 - 1) / np.sqrt(2)
    resid = delta - (eps * (0.1 * 1 + 0.2 * 0.5) + g * -0.3)
    assert eps ** 2 * 1.25 + g ** 2 < 2                            # a plain LMS step: no normalisation
    w = np.array([0.1, 0.2, -0.3]) + 0.4 * resid * np.array([eps * 1.0, eps * 0.5, g])
    np.testing.assert_allclose(pol.w, w)
    W = np.array([2.0, -1.0]) * (1 - 0.4 * 0.01) + 0.4 * 4.0 * w[:2]
    np.testing.assert_allclose(pol.W[0], W)
    np.testing.assert_allclose(pol.W_mean[0], np.array([2.0, -1.0]) + 0.5 * (W - [2.0, -1.0]))
    assert pol.log_sigma == pytest.approx(np.log(4.0) + 0.4 * w[2] / np.sqrt(2))


@pytest.mark.parametrize("delta", [0.25, -0.25])
def test_cacla_update_against_hand_computation(delta):
    """CACLA: a better-than-expected action pulls the mean and sigma towards it (the action
    clipped to the increments' range first); a worse one teaches nothing."""
    from pursuit.model.policies import GaussianPolicy

    cfg = config(**{**GAUSS, "gaussian_rule": "cacla"}, cacla_rate=0.1, sigma_rate=0.01, actor_init=0.0)
    pol = GaussianPolicy((-8.0, 8.0), 2, cfg, np.random.default_rng(0))
    pol.W[:] = pol.W_mean[:] = [[2.0, -1.0]]
    x = np.array([1.0, 0.5])
    pol.update(x, 11.5, np.array([1.5, 4.0]), delta, cfg, mean_rate=0.5)   # done: 8.0
    if delta < 0:
        np.testing.assert_array_equal(pol.W, [[2.0, -1.0]])
        assert pol.log_sigma == pytest.approx(np.log(4.0))
        return
    W = np.array([2.0, -1.0]) * (1 - 0.1 * 0.01) + 0.1 * (8.0 - 1.5) * x
    np.testing.assert_allclose(pol.W[0], W)
    np.testing.assert_allclose(pol.W_mean[0], np.array([2.0, -1.0]) + 0.5 * (W - [2.0, -1.0]))
    assert np.exp(pol.log_sigma) ** 2 == pytest.approx(16 + 0.01 * (6.5 ** 2 - 16))


def test_gaussian_samples_greedy_and_limits():
    from pursuit.model.policies import GaussianPolicy

    cfg = config(**GAUSS)
    pol = GaussianPolicy((-32.0, 0.0, 16.0), 3, cfg, np.random.default_rng(1))
    rng = np.random.default_rng(2)
    dist = np.array([3.0, 4.0])
    a = np.array([pol.sample(dist, rng) for _ in range(20000)])
    assert abs(a.mean() - 3.0) < 0.1 and abs(a.std() - 4.0) < 0.1
    pol.W_mean[:] = [[1.0, 2.0, 0.0]]
    assert pol.greedy(np.array([1.0, 1.0, 5.0])) == pytest.approx(3.0)
    assert pol.increment(40.0) == 32.0 and pol.increment(-50.0) == -32.0 and pol.increment(1.5) == 1.5
    # sigma stays in [sigma_min, sigma_max] whatever the steps say; a draw far in the tail
    # (eps = 100) moves the fit by a bounded step: w's change along psi is at most 2 alpha_n
    x = np.array([0.0, 0.6, 0.8])
    for delta in (1e3, -1e3):
        for _ in range(200):
            pol.update(x, 100.0, np.array([0.0, 1.0]), delta, cfg)
        assert pol.distribution(x)[1] == pytest.approx(16.0 if delta > 0 else 0.5)
        assert np.all(np.isfinite(pol.w)) and np.abs(pol.w).max() < 1e3 / 100


@pytest.mark.rounding
@pytest.mark.parametrize("rule", ["natural", "cacla"])
def test_compiled_gaussian_actor_critic_equals_the_model(rule):
    """The Gaussian policy's kernels against the model's NumPy steps over 50 transitions: the
    same weights, averages and sigma to 1e-12 (sums in another order)."""
    from pursuit.model.actor_critic import NaturalActorCritic as PlainActorCritic

    cfg = config(**{**GAUSS, "gaussian_rule": rule}, sigma_rate=0.05, policy_average_rate=0.05)
    fast = NaturalActorCritic(40, cfg, np.random.default_rng(3))
    plain = PlainActorCritic(40, cfg, np.random.default_rng(3))
    assert type(fast.policies[0]).__name__ == "CompiledGaussianPolicy"
    rng = np.random.default_rng(4)
    for _ in range(50):
        x, x_next = rng.normal(size=40) / 6, rng.normal(size=40) / 6
        dists = [p.distribution(x) for p in plain.policies]
        for pf, d in zip(fast.policies, dists):
            np.testing.assert_allclose(pf.distribution(x), d, rtol=1e-12, atol=1e-12)
        actions = tuple(float(d[0] + d[1] * rng.normal()) for d in dists)
        r = float(rng.normal())
        assert fast.update(x, actions, dists, r, x_next) == pytest.approx(
            plain.update(x, actions, dists, r, x_next), rel=1e-12, abs=1e-15)
    for pf, pp in zip(fast.policies, plain.policies):
        for name in ("W", "w", "W_mean"):
            np.testing.assert_allclose(getattr(pf, name), getattr(pp, name), rtol=0, atol=1e-12, err_msg=name)
        assert pf.log_sigma == pytest.approx(pp.log_sigma, rel=1e-12)


def _bandit(cfg, steps=20000):
    """Two contexts with best velocity changes +10 and -6 deg/s (off the discrete set), reward
    -((increment - best) / 10)^2, gamma 0; returns the pan policy after ``steps``."""
    ac = NaturalActorCritic(3, cfg, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    contexts = [np.array([1.0, 0.0, 1.0]) / np.sqrt(2), np.array([0.0, 1.0, 1.0]) / np.sqrt(2)]
    pan = ac.policies[0]
    for _ in range(steps):
        c = int(rng.integers(2))
        dists = [p.distribution(contexts[c]) for p in ac.policies]
        actions = tuple(p.sample(d, rng) for p, d in zip(ac.policies, dists))
        ac.update(contexts[c], actions, dists, -((pan.increment(actions[0]) - (10.0, -6.0)[c]) / 10) ** 2,
                  contexts[c])
    return pan, contexts


@pytest.mark.parametrize("rule, mean, step", [("natural", "linear", "gradient"), ("cacla", "linear", "gradient"),
                                              ("cacla", "mixture", "gradient"), ("cacla", "mixture", "normalised")])
def test_gaussian_policy_learns_a_contextual_bandit(rule, mean, step):
    """Two contexts, each with its best velocity change (+10 and -6 deg/s), reward
    -((a - best) / 10)^2, no future (gamma 0): from a zero mean the greedy action comes
    within 1 deg/s of each best action, and sigma shrinks from 8, with each rule and mean."""
    cfg = config(policy="gaussian", gaussian_rule=rule, gaussian_mean=mean, gamma=0.0, xi_J=0.01,
                 actor_init=0.0, critic_init=0.0, sigma_init=8.0, sigma_min=0.5, policy_average_rate=0.0,
                 mixture_step=step)
    pan, contexts = _bandit(cfg)
    for c, best in enumerate((10.0, -6.0)):
        assert pan.greedy(contexts[c]) == pytest.approx(best, abs=1.0)
    assert pan.distribution(contexts[0])[1] < 4.0


def test_cacla_mixture_step_against_hand_computation():
    """The mixture mean's CACLA step: the gradient of -(a - mu)^2 / 2 through the softmax."""
    from pursuit.model.policies import GaussianPolicy

    cfg = config(policy="gaussian", gaussian_mean="mixture", cacla_rate=0.1, sigma_rate=0.0,
                 sigma_init=4.0, actor_init=0.0, temperature=2.0)
    pol = GaussianPolicy((-8.0, 0.0, 8.0), 2, cfg, np.random.default_rng(0))
    pol.W[:] = pol.W_mean[:] = [[0.5, 0.0], [0.0, 0.0], [0.0, 1.0]]
    x = np.array([1.0, 2.0])
    pi = softmax(np.array([0.5, 0.0, 2.0]) / 2.0)
    mu = float(np.array([-8.0, 0.0, 8.0]) @ pi)
    assert pol.mean(x) == pytest.approx(mu)
    W0 = pol.W.copy()
    pol.update(x, mu + 3.0, np.array([mu, 4.0]), 0.1, cfg, mean_rate=1.0)
    g = pi * (np.array([-8.0, 0.0, 8.0]) - mu) / (2.0 * 8.0)
    np.testing.assert_allclose(pol.W, W0 + 0.1 * 3.0 * np.outer(g, x))
    assert pol.mean(x) > mu                                   # towards the good action
    np.testing.assert_array_equal(pol.W_mean, pol.W)
    assert pol.greedy(x) == pytest.approx(pol.mean(x))


def test_cacla_mixture_normalised_step_moves_the_mean_as_a_linear_mean():
    """``mixture_step = "normalised"``: the step is the gradient's direction divided by ``|j|^2``,
    so that to first order the mean at ``x`` moves by ``cacla_rate (a - mu) |x|^2``, whether
    the softmax is spread evenly or polarised onto the extreme increments (where the plain
    gradient's step is ~4x larger here)."""
    from pursuit.model.policies import GaussianPolicy

    acts = np.array([-32.0, -4.0, 0.0, 4.0, 32.0])
    x = np.array([0.6, -0.3])
    moved = {}
    for step in ("gradient", "normalised"):
        cfg = config(policy="gaussian", gaussian_mean="mixture", cacla_rate=1e-4, sigma_rate=0.0,
                     sigma_init=4.0, actor_init=0.0, temperature=2.0, mixture_step=step)
        for name, W0 in (("even", np.zeros((5, 2))), ("polar", np.array([[6.0, 0.0], [0, 0], [0, 0], [0, 0], [6.0, 0.0]]))):
            pol = GaussianPolicy(acts, 2, cfg, np.random.default_rng(0))
            pol.W[:] = pol.W_mean[:] = W0
            mu = pol.mean(x)
            pi = softmax(W0 @ x / 2.0)
            j = pi * (acts - mu) / 2.0
            a = mu + 5.0
            pol.update(x, a, np.array([mu, 4.0]), 0.1, cfg, mean_rate=1.0)
            scale = max(float(j @ j), 1.0) if step == "normalised" else 32.0
            np.testing.assert_allclose(pol.W, W0 + 1e-4 * 5.0 / scale * np.outer(j, x), rtol=1e-12)
            moved[step, name] = (pol.mean(x) - mu) / (1e-4 * 5.0 * float(x @ x))
    assert moved["normalised", "even"] == pytest.approx(1.0, rel=1e-3)
    assert moved["normalised", "polar"] == pytest.approx(1.0, rel=1e-3)
    assert moved["gradient", "polar"] > 3 * moved["gradient", "even"]


def test_softmax_gaussian_policy_refines_the_softmax_off_its_grid():
    """The softmax alone can only answer 8 or 16 for a best change of 10 (and -4 or -8 for -6);
    with the Gaussian residual the greedy increments come within 1 deg/s of both, and the
    softmax under it still picks the nearest component's neighbourhood."""
    cfg = config(policy="softmax_gaussian", gamma=0.0, xi_J=0.01, actor_init=0.0, critic_init=0.0,
                 policy_average_rate=0.0)
    pan, contexts = _bandit(cfg)
    greedy = [pan.increment(pan.greedy(x)) for x in contexts]
    assert greedy[0] == pytest.approx(10.0, abs=1.0) and greedy[1] == pytest.approx(-6.0, abs=1.0)
    assert pan.actions[pan.greedy(contexts[0])[0]] in (8.0, 16.0)
    softmax_only, _ = _bandit(config(policy="softmax", gamma=0.0, xi_J=0.01, actor_init=0.0,
                                     critic_init=0.0, policy_average_rate=0.0))
    assert abs(softmax_only.increment(softmax_only.greedy(contexts[0])) - 10.0) >= 2.0


@pytest.mark.rounding
def test_softmax_gaussian_residual_stays_between_the_neighbours_and_resumes():
    """A sampled residual never leaves the span to the neighbouring increments (the extremes
    only inwards), the compiled policy draws the same actions as the model's, and the state
    round-trips through state_dict (actions as a checkpoint stores them: lists)."""
    from pursuit.model.actor_critic import NaturalActorCritic as PlainActorCritic

    cfg = config(policy="softmax_gaussian", sigma_init=16.0, actor_init=0.3)
    fast = NaturalActorCritic(5, cfg, np.random.default_rng(2))
    plain = PlainActorCritic(5, cfg, np.random.default_rng(2))
    assert type(fast.policies[0]).__name__ == "CompiledSoftmaxGaussianPolicy"
    pol = plain.policies[0]
    pol.U[:] = np.random.default_rng(3).normal(0, 40, pol.U.shape)
    fast.policies[0].load_state_dict(pol.state_dict())
    acts = pol.actions
    r1, r2 = np.random.default_rng(5), np.random.default_rng(5)
    x = np.random.default_rng(4).normal(size=5)
    for _ in range(300):
        a = pol.sample(pol.distribution(x), r1)
        assert fast.policies[0].sample(fast.policies[0].distribution(x), r2) == pytest.approx(a, rel=1e-12)
        b, r = pol.action_of(list(a))
        lo = acts[b - 1] if b > 0 else acts[b]
        hi = acts[b + 1] if b < len(acts) - 1 else acts[b]
        assert lo <= pol.increment((b, r)) <= hi
    again = type(pol)(acts, 5, cfg, np.random.default_rng(9))
    again.load_state_dict(pol.state_dict())
    assert again.greedy(x) == pol.greedy(x)
    again.use_current_weights()
    np.testing.assert_array_equal(again.U_mean, pol.U)


@pytest.mark.rounding
def test_compiled_residual_policy_equals_the_model():
    """The residual's kernels (means, CACLA step, running average, the scale's step) against
    the model's NumPy over 200 transitions from the same state and draws: the same weights,
    averages and scale to 1e-12 (sums in other orders), half the transitions with delta > 0."""
    from pursuit.engine.actor_critic import CompiledSoftmaxGaussianPolicy
    from pursuit.model.policies import SoftmaxGaussianPolicy

    cfg = config(policy="softmax_gaussian", sigma_init=12.0, sigma_rate=0.05, actor_init=0.3)
    acts = cfg.pan_actions
    plain = SoftmaxGaussianPolicy(acts, 40, cfg, np.random.default_rng(0))
    plain.U[:] = np.random.default_rng(1).normal(0, 0.5, plain.U.shape)
    plain.U_mean[:] = plain.U
    fast = CompiledSoftmaxGaussianPolicy(acts, 40, cfg, np.random.default_rng(0))
    fast.load_state_dict(plain.state_dict())
    rng, draws = np.random.default_rng(2), np.random.default_rng(3)
    scales = set()
    for _ in range(200):
        x = rng.normal(size=40) / 6
        d_p, d_f = plain.distribution(x), fast.distribution(x)
        np.testing.assert_allclose(d_f, d_p, rtol=1e-12, atol=1e-12)
        a = plain.sample(d_p, draws)
        delta = float(rng.normal())
        plain.update(x, a, d_p, delta, cfg, 0.1)
        fast.update(x, a, d_f, delta, cfg, 0.1)
        scales.add(round(plain.log_c, 9))
    for k, v in plain.state_dict().items():
        np.testing.assert_allclose(fast.state_dict()[k], v, rtol=1e-12, atol=1e-12, err_msg=k)
    assert len(scales) > 50 and not np.allclose(plain.U_mean, plain.U)     # both steps took part
