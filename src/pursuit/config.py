"""Every parameter of the model, in one dataclass tree.

The paper's setup (Teulière et al. 2015, §2-3, completed by ``docs/design.md``) is
bundled: ``Config.from_toml("paper")``, ``pursuit train --config paper``. The
defaults, ``Config()``, are that setup with the additions this project measured to
learn faster and track closer (docs/results.md); :func:`departures` lists them, and
:class:`Config`'s docstring and ``pursuit train --help`` print that list.

A configuration is read from TOML (``Config.from_toml``), can be overridden with
dotted ``section.key=value`` pairs, and is validated as a whole
(``Config.validate``): an unknown key, a wrong type or an out-of-range value
raises :class:`ConfigError` with a one-line message that names the key. Each field
carries its help text and its allowed range in ``metadata``; ``pursuit train
--help`` lists every key from them (:func:`describe`). This module imports nothing
of the package: every other module may import it.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# Setups that ship with pursuit (src/pursuit/presets/NAME.toml), for --config NAME
BUNDLED = ("paper",)
# The photograph sets that ship with pursuit (pursuit.textures), for world.textures
TEXTURE_SETS = ("train", "test", "low_texture")
# The keys that name a part of the model from a registry, or "module:name" (pursuit.model.rules)
PLUGINS = ("coding.basis_rule", "actor_critic.policy", "actor_critic.reward")
# The rates schedule.rates may anneal (pursuit.model.schedule)
SCHEDULED = ("bases", "actor", "critic", "exploration")


# Sections added after runs were first saved, with the values of a run saved before them:
# [schedule] (the rates annealed by default from 50,000) did not exist, so such a run's were constant
_BEFORE_SECTIONS = {"schedule": {"start": 0}}


class ConfigError(ValueError):
    """A configuration value that cannot be used (the message names it)."""


def _f(default: Any, doc: str, lo: float | None = None, hi: float | None = None,
       lo_open: bool = False, choices: tuple | None = None):
    """A config field with its help text and allowed range."""
    meta = {"doc": doc, "lo": lo, "hi": hi, "lo_open": lo_open, "choices": choices}
    if isinstance(default, (list, tuple)):
        return field(default_factory=lambda: tuple(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass
class CameraConfig:
    """Pinhole camera-eye (docs/design.md §1)."""

    width: int = _f(320, "image width in pixels", 16, 4096)
    height: int = _f(240, "image height in pixels", 16, 4096)
    focal_px: float = _f(257.0, "focal length in pixels (1 deg ~ 4.49 px at the centre)", 1.0, 1e5)


@dataclass
class EyeConfig:
    """Eye velocity limits and position resets (paper §3.1)."""

    max_pan_velocity: float = _f(30.0, "pan velocity limit, deg/s (commands are clipped)", 0.0, 1000.0, True)
    max_tilt_velocity: float = _f(20.0, "tilt velocity limit, deg/s", 0.0, 1000.0, True)
    pan_reset: float = _f(25.0, "|pan| in deg at which the eye is put back to 0", 0.0, 80.0, True)
    tilt_reset: float = _f(15.0, "|tilt| in deg at which the eye is put back to 0", 0.0, 80.0, True)


@dataclass
class WorldConfig:
    """The textured plane and its motion schedule (paper §3.1, docs/design.md §2)."""

    dt: float = _f(0.1, "seconds per iteration", 0.0, 10.0, True)
    plane_distance: float = _f(1.0, "distance of the fronto-parallel plane, m", 0.0, 100.0, True)
    plane_width: float = _f(2.0, "plane width in m (height follows the texture's aspect ratio)", 0.0, 100.0, True)
    background: float = _f(0.5, "grey level where a ray misses the plane", 0.0, 1.0)
    max_pan_speed: float = _f(25.0, "object velocity v_H is drawn uniformly in +-this, deg/s", 0.0, 1000.0)
    max_tilt_speed: float = _f(15.0, "object velocity v_V is drawn uniformly in +-this, deg/s", 0.0, 1000.0)
    velocity_interval: int = _f(20, "iterations between new object velocities", 1, 10**9)
    reversal_interval: int = _f(10, "iterations between reversals of the object velocity", 1, 10**9)
    texture_interval: int = _f(200, "iterations between new textures", 1, 10**9)
    textures: str = _f("train", "'train', 'test' (the bundled split) or a folder of images")
    rotation: float = _f(0.0, "rotation of the input images in deg (perturbation of paper §3.2.3)", -360.0, 360.0)
    simulator: str = _f("pursuit", "'pursuit': the project's exact renderer; 'icub': the iCub's right eye in "
                        "MuJoCo (pursuit.worlds.icub; pip install 'pursuit[icub]')", choices=("pursuit", "icub"))


@dataclass
class BodyConfig:
    """The eye's optics and motors as they really are, unknown to the model (docs/design.md §2):
    changes of the body, the self-calibration tests of docs/body.md. The defaults are the
    body of §1, the one every other setting assumes."""

    focal_scale: float = _f(1.0, "the lens's focal length as a multiple of camera.focal_px (a zoom)",
                            0.0, 100.0, True)
    lens_k1: float = _f(0.0, "radial distortion of the lens, r_d = r (1 + k1 r^2) in focal units "
                        "(< 0: barrel)", -0.3, 1.0)
    pan_gain: float = _f(1.0, "the pan motor turns the eye by this times its command (< 0: wired "
                         "backwards)", -100.0, 100.0)
    tilt_gain: float = _f(1.0, "the tilt motor's gain", -100.0, 100.0)
    swap_axes: bool = _f(False, "the pan command drives the tilt motor and the tilt command the pan "
                         "motor (cables swapped)")
    change_at: int = _f(0, "training iteration from which this body holds (before it: the default "
                        "body); 0: from the start", 0, 10**10)

    @property
    def changed(self) -> bool:
        """Differs from the default body (in anything but when)."""
        return dataclasses.replace(self, change_at=0) != BodyConfig()


@dataclass
class ScaleConfig:
    """One sparse coder: its foveal window and dictionary (paper §2.2)."""

    window: int = _f(72, "side of the central window in pixels", 8, 4096)
    pyramid_levels: int = _f(0, "Gaussian pyramid reductions (each halves the window)", 0, 6)
    patch: int = _f(8, "patch side in pixels", 2, 64)
    stride: int = _f(8, "patch stride in (reduced) pixels", 1, 64)
    n_bases: int = _f(288, "dictionary size N", 1, 100000)
    n_coefficients: int = _f(10, "non-zero coefficients per patch (matching pursuit steps)", 1, 1000)
    eta: float = _f(0.5, "learning rate of the bases (docs/design.md §3)", 0.0, 100.0)
    contrast_floor: float = _f(0.0, "sigma of the patch normalisation p / sqrt(|p|^2 + sigma^2); 0: unit "
                               "norm as in the paper; > 0 keeps low-contrast patches (noise) small", 0.0, 100.0)
    pooling: str = _f("mean", "pooled features: 'mean' over patches (eq. 4) or 'energy': the sum divided "
                      "by the patch energy / 2 (the same for unit-norm patches; weights patches by contrast)",
                      choices=("mean", "energy"))

    @property
    def reduced(self) -> int:
        """Side of the window after the pyramid."""
        return self.window >> self.pyramid_levels

    @property
    def grid(self) -> int:
        """Patches per side."""
        return (self.reduced - self.patch) // self.stride + 1

    @property
    def n_patches(self) -> int:
        return self.grid**2

    @property
    def dim(self) -> int:
        """Length of a spatio-temporal patch, eq. (1)."""
        return 2 * self.patch**2


def _coarse() -> ScaleConfig:
    return ScaleConfig(window=96, pyramid_levels=2, patch=8, stride=2)


def _fine() -> ScaleConfig:
    return ScaleConfig(window=72, pyramid_levels=0, patch=8, stride=4)


def _coarser() -> ScaleConfig:
    return ScaleConfig(window=192, pyramid_levels=3, patch=8, stride=2)


@dataclass
class CodingConfig:
    """The sparse coders: the paper's two, and a third, coarser one of this project (a 192 px window
    at 1/8 resolution, which sees slips too large for the coarse scale's patches). ``scales``
    selects which take part (Fig. 8); the default codes all three."""

    coarse: ScaleConfig = field(default_factory=_coarse)
    fine: ScaleConfig = field(default_factory=_fine)
    scales: str = _f("coarser+coarse+fine", "scales used (the paper: coarse+fine; the default adds the "
                     "coarser one, which sees the large slips: docs/beyond.md)",
                     choices=("coarse+fine", "coarse", "fine", "coarser+coarse+fine", "coarser+coarse", "coarser"))
    learn_every: int = _f(1, "training iterations per basis step (eq. 3) of every scale: 2 learns the bases on "
                          "every other iteration (the others still code, reward and act), half the basis "
                          "steps' cost", 1, 10**6)
    gram_every: int = _f(1, "basis steps per update of the Gram matrix G = D D^T that matching pursuit reads "
                         "(eq. 2 on the correlations): 1 keeps G exact; n > 1 recomputes it on every n-th step "
                         "only, so that between it lags the bases by up to n - 1 steps (an approximation of "
                         "matching pursuit that saves G's upkeep)", 1, 1000)
    gram_refresh: int = _f(1000, "iterations between exact recomputations of the Gram matrix", 1, 10**9)
    gram_update: str = _f("auto", "how the compiled coders keep the Gram matrix D D^T after a basis step: "
                          "'low-rank' (an exact update, its cost grows with the patches squared), 'recompute' "
                          "(one product), 'auto' (recompute where a scale has more patches than half its bases); "
                          "the same model to rounding", choices=("auto", "low-rank", "recompute"))
    precision: str = _f("float32", "arithmetic of the compiled sparse coders (float32: faster; "
                        "float64: as the plain model)", choices=("float32", "float64"))
    basis_rule: str = _f("gradient", "the basis step: 'gradient' (eq. 3, a compiled kernel), 'mirrored' "
                         "(the same on bases closed under time reversal, plain NumPy; measured no better: its error has "
                         "two minima off zero, docs/continuous.md), or "
                         "'module:function' or 'path/file.py:function', a rule of your own, rule(D, code, eta) "
                         "-> D, run as plain NumPy (docs/extending.md)")
    coarser: ScaleConfig = field(default_factory=_coarser)

    @property
    def active(self) -> tuple[str, ...]:
        return tuple(self.scales.split("+"))


@dataclass
class ActorCriticConfig:
    """Natural actor-critic (Bhatnagar et al. 2009, Alg. 3; docs/design.md §4)."""

    gamma: float = _f(0.3, "discount factor of eq. (5)", 0.0, 1.0)
    xi_J: float = _f(0.01, "rate of the average-reward estimate J", 0.0, 1.0)
    alpha_v: float = _f(0.4, "critic learning rate", 0.0, 100.0)
    alpha_n: float = _f(0.4, "natural-gradient learning rate", 0.0, 100.0)
    alpha_p: float = _f(0.2, "actor (policy) learning rate (the paper: 0.4; docs/results.md's sweep)", 0.0, 100.0)
    weight_decay: float = _f(0.01, "actor weight decay lambda", 0.0, 1.0)
    policy: str = _f("softmax_gaussian", "the policy of each axis (pursuit.model.policies): 'softmax', the paper's "
                     "discrete policy over pan_actions / tilt_actions (eqs. 7-8); 'gaussian', a continuous "
                     "velocity change per axis, N(W x, sigma^2), mean and sigma learned (docs/design.md §4); "
                     "'softmax_gaussian', the softmax picks an increment, a learned Gaussian residual makes it "
                     "continuous (a mixture of Gaussians); or 'module:Class' or 'path/file.py:Class', a "
                     "policy of your own, run as plain NumPy (docs/extending.md)")
    temperature: float = _f(1.0, "softmax temperature T of eq. (8)", 0.0, 1e6, True)
    sigma_init: float = _f(8.0, "Gaussian policy: the exploration sigma it starts from, deg/s (softmax_gaussian: "
                           "the residual's scale c starts at sigma_init / 8, in half-gaps of the increments)",
                           0.0, 1e3, True)
    sigma_min: float = _f(1.0, "Gaussian policy: the least sigma it may learn, deg/s", 0.0, 1e3, True)
    sigma_max: float = _f(16.0, "Gaussian policy: the largest sigma it may learn, deg/s", 0.0, 1e3, True)
    gaussian_rule: str = _f("cacla", "Gaussian policy: how the actor learns: 'cacla', towards actions that did "
                            "better than expected (van Hasselt & Wiering 2007); 'natural', the natural gradient "
                            "of Algorithm 3 (measured to diverge: docs/continuous.md)", choices=("cacla", "natural"))
    gaussian_mean: str = _f("linear", "Gaussian policy: its mean, 'linear' (W x) or 'mixture' (the expected "
                            "increment of a softmax over pan_actions / tilt_actions; CACLA only; measured to "
                            "polarise onto the extreme increments and diverge: docs/continuous.md)",
                            choices=("linear", "mixture"))
    mixture_step: str = _f("gradient", "Gaussian policy, mixture mean: CACLA's step on the softmax, 'gradient' "
                           "(d mu / d W, scaled by the increments' range) or 'normalised' (divided by "
                           "|d mu / d z|^2: the mean moves as a linear mean would, however the softmax "
                           "spreads; docs/continuous.md)", choices=("gradient", "normalised"))
    cacla_rate: float = _f(0.1, "Gaussian policy, CACLA: rate of the mean's step towards a good action (and of "
                           "softmax_gaussian's residual means)", 0.0, 10.0)
    sigma_rate: float = _f(1e-3, "Gaussian policy, CACLA: rate of sigma^2's step towards a good action's squared "
                           "deviation (0: sigma stays at sigma_init)", 0.0, 1.0)
    gaussian_decay: float = _f(0.0, "Gaussian policy: the decay lambda of the mean's weights (weight_decay is "
                               "the softmax's: on a mean it is a pull towards a = 0 that the natural step, "
                               "which shrinks with sigma, cannot hold against)", 0.0, 1.0)
    pan_actions: tuple = _f((-32.0, -16.0, -8.0, -4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0),
                            "pan velocity changes, deg/s (the paper's 9 and +-1, +-2: docs/beyond.md)")
    tilt_actions: tuple = _f((-24.0, -16.0, -8.0, -4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 24.0),
                             "tilt velocity changes, deg/s (the paper's 9 and +-1, +-2)")
    actor_init: float = _f(0.4, "actor weights start uniform in +-this", 0.0, 100.0)
    critic_init: float = _f(0.05, "critic weights start uniform in +-this", 0.0, 100.0)
    feature_norm: str = _f("zscore", "feature scaling before the actor-critic", choices=("zscore", "none"))
    feature_norm_rate: float = _f(1e-2, "rate of the running mean and variance of the features", 0.0, 1.0, True)
    feature_prior_rate: float = _f(1e-4, "rate of the slow feature moments a controller restarts from "
                                   "at reset (never used in training)", 0.0, 1.0, True)
    adapt_at_test: bool = _f(True, "the feature normaliser keeps adapting in test mode (bases, weights frozen)")
    reward: str = _f("coding", "the reward: 'coding', -(e_C + e_F) of eq. (5), or "
                     "'module:function' or 'path/file.py:function', reward(errors) -> float with errors "
                     "{scale: e} (docs/extending.md)")
    policy_average_rate: float = _f(1e-5, "rate of the running average of the actor weights that the greedy "
                                    "(test-mode) policy uses: a memory of at most 1/rate iterations and at most "
                                    "a tenth of those so far; 0: the current weights, as in the paper", 0.0, 1.0)


@dataclass
class JumpsConfig:
    """Frame pairs that span a jump of the image (docs/design.md §4, docs/jumps.md): the eye's own
    re-centring, which the agent may know (an efference copy), and a new scene, which it must
    tell from what it sees. On such a pair the agent takes no action (``v(k+1) = v(k-1)``) and
    no transition that the pair's reward would close is learned from."""

    efference_copy: bool = _f(True, "the agent is told when the eye was re-centred between two frames "
                              "(in training by the world, at test by Controller.step(frame, eye_reset=True))")
    detector: str = _f("off", "'learned': a read-out of the features that learns to tell a new scene from "
                       "pairs the agent makes of frames far apart (measured to take large slips for new scenes too: "
                       "docs/jumps.md); 'off'", choices=("off", "learned"))
    threshold: float = _f(0.5, "P(jump) above which the learned detector reports a jump", 0.0, 1.0)
    rate: float = _f(0.05, "learning rate of the detector's read-out", 0.0, 10.0, True)
    every: int = _f(10, "iterations between the made-up jump pairs the detector learns from (each costs a "
                    "coding of both scales)", 1, 10**6)
    memory: int = _f(250, "the remembered frame of a made-up jump pair is between this and twice this many "
                     "iterations old", 1, 10**6)
    slip_lag: int = _f(0, "the detector also learns that a pair of frames this many iterations apart "
                       "(with no reset of the eye between them) is no jump: one scene under a larger slip, "
                       "so that a large slip is not taken for a new scene; 0: not", 0, 100)


@dataclass
class SenseConfig:
    """The slip sense a trained model calibrates from its own commands (:mod:`pursuit.training.calibration`,
    docs/continuous.md): at the end of ``pursuit train`` (or by ``pursuit calibrate``) the
    greedy model watches the training textures on the test schedule, its commands jittered,
    and fits a read-out of the retinal slip on the changes of the velocities it commanded (the
    efference copy; no label from the world). It is kept in the model file, and the model then
    takes its small velocity changes from it. Then the body sense, which a model that adapts to
    its body fits on (``body``, :mod:`pursuit.model.self_calibration`). Not part of training:
    it changes nothing the training learns, so a run may be resumed under other values."""

    calibrate: bool = _f(True, "calibrate the slip sense when the training completes (the paper: no such sense)")
    sequences: int = _f(300, "test-schedule sequences of the training textures it is calibrated on", 1, 10**6)
    sigma: float = _f(2.0, "SD of the jitter added to the greedy commands while it calibrates, deg/s", 0.0, 100.0)
    ridge: float = _f(1.0, "ridge penalty of its regression", 0.0, 1e9, True)
    small: float = _f(2.5, "it replaces the policy's velocity changes up to this size, deg/s", 0.0, 1000.0)
    span: float = _f(3.0, "... where the slip it senses is within this, deg/s", 0.0, 1000.0, True)
    wide: float = _f(40.0, "a wider range the calibration also tries (small = span = this: the sense then takes "
                     "nearly every change); it is kept where the model's commands earn a better reward under it, "
                     "their own coding error, on trial_sequences more sequences, by confidence standard errors "
                     "(docs/continuous.md); 0: small and span only", 0.0, 1000.0)
    trial_sequences: int = _f(60, "sequences of the training textures each range is tried on", 2, 10**6)
    confidence: float = _f(2.0, "standard errors of the paired difference of the sequences' mean rewards by which "
                           "the wide range must earn more to be kept", 0.0, 100.0)
    body: bool = _f(True, "also calibrate the body sense, which a controller that adapts to its body fits on "
                    "(Controller.load(path, adapt=True), docs/body.md)")
    body_sequences: int = _f(100, "sequences of the training textures its wide read-out is calibrated on", 1, 10**6)
    body_sigma: float = _f(8.0, "SD of the jitter while the wide read-out calibrates, deg/s: wide, so that it reads "
                           "large slips", 0.0, 100.0, True)
    body_ideal_sequences: int = _f(150, "sequences (no jitter) over which the read-out's map of the commands in this "
                                   "body is fitted", 1, 10**6)


@dataclass
class ScheduleConfig:
    """Learning rates annealed once the bases settle (:mod:`pursuit.model.schedule`). Before
    ``start`` every rate is the configured one; from it, the rates ``rates`` names are multiplied
    by ``max(floor, (start / k) ** power)`` at iteration ``k``, a factor that changes every
    :data:`pursuit.model.schedule.BLOCK` iterations. By default the bases' and the actor's rates
    fall from 50,000 (docs/performance.md, "Ways to weigh"); the paper keeps them constant."""

    start: int = _f(50000, "iteration from which the rates fall; 0: constant rates (the paper)", 0, 10**10)
    power: float = _f(1.0, "the rates fall as (start / k) ** power: 1 is the Robbins-Monro 1/k, 0.5 a gentler fall",
                      0.0, 10.0, True)
    floor: float = _f(0.25, "the least factor of a rate", 0.0, 1.0)
    rates: str = _f("bases+actor", "the rates annealed, joined by '+': 'bases' (coding.*.eta), 'actor' (alpha_n, "
                    "alpha_p, cacla_rate), 'critic' (alpha_v), 'exploration' (the softmax temperature: colder)")


@dataclass
class TrainingConfig:
    """The online training loop and what it records."""

    iterations: int = _f(1_000_000, "training iterations (the paper: 1M)", 0, 10**10)
    seed: int = _f(0, "seed of every random draw of the run", 0, 2**63 - 1)
    checkpoint_every: int = _f(50_000, "iterations between checkpoints", 1, 10**10)
    snapshot_every: int = _f(50_000, "iterations between kept model snapshots (0 = none)", 0, 10**10)
    metrics_every: int = _f(1000, "iterations between rows of metrics.csv", 1, 10**9)
    mae_window: int = _f(1000, "measurements per MAE window (paper: 1000)", 1, 10**9)
    threads: int = _f(2, "threads of one training: 2 codes the scales in parallel (three: two on one "
                        "thread; the same run to "
                        "rounding, another compilation of the kernels; "
                        "use 1 when several trainings share the cores)", 1, 2)
    adapt: bool = _f(False, "the agent adapts to its body as it trains, as Controller.load(path, adapt=True) "
                     "does at test: a body map between its commands and its motors, fitted on its body sense "
                     "(docs/body.md); for a run branched (pursuit train --from) from a model that holds one")
    engine: str = _f("compiled", "'compiled': the model on the compiled engine; 'plain': the model as "
                     "written, plain NumPy in float64 (~20x slower; the same model to rounding)",
                     choices=("compiled", "plain"))


@dataclass
class Config:
    """The whole model. ``Config()``: ``pursuit train``'s default; ``Config.from_toml("paper")``:
    the paper's setup. The default departs from the paper's setup in (:func:`departures`):
    """

    camera: CameraConfig = field(default_factory=CameraConfig)
    eye: EyeConfig = field(default_factory=EyeConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    body: BodyConfig = field(default_factory=BodyConfig)
    coding: CodingConfig = field(default_factory=CodingConfig)
    actor_critic: ActorCriticConfig = field(default_factory=ActorCriticConfig)
    jumps: JumpsConfig = field(default_factory=JumpsConfig)
    sense: SenseConfig = field(default_factory=SenseConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    training: TrainingConfig = field(default_factory=TrainingConfig)

    # ------------------------------------------------------------------ I/O
    @classmethod
    def from_dict(cls, data: dict) -> "Config":
        cfg = _build(cls, data, "")
        cfg.validate()
        return cfg

    @classmethod
    def from_saved(cls, data: dict) -> "Config":
        """The configuration a run saved (a checkpoint's or a model file's). A section that did
        not exist when the run was saved takes the values that run trained with
        (:data:`_BEFORE_SECTIONS`), not today's defaults: an old run resumed, branched or tested
        is the run it was."""
        return cls.from_dict({**_BEFORE_SECTIONS, **data})

    @classmethod
    def from_toml(cls, path: str | Path) -> "Config":
        """A TOML file of parameters (missing keys: the defaults), or the name of a bundled
        setup (:data:`BUNDLED`: ``"paper"``, the paper's model) where no such file exists."""
        path = Path(path)
        if not path.exists() and str(path) in BUNDLED:
            path = Path(__file__).parent / "presets" / f"{path}.toml"
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise ConfigError(f"config file {path} does not exist") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(f"config file {path} is not valid TOML: {exc}") from None
        return cls.from_dict(data)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def to_toml(self) -> str:
        return _to_toml(self.to_dict())

    def override(self, assignments: list[str]) -> "Config":
        """Return a copy with ``section.key=value`` assignments applied (TOML values)."""
        data = self.to_dict()
        for item in assignments:
            key, sep, raw = item.partition("=")
            if not sep:
                raise ConfigError(f"override {item!r} is not of the form section.key=value")
            try:
                value = tomllib.loads(f"v = {raw}")["v"]
            except tomllib.TOMLDecodeError:
                value = raw  # a bare word is a string
            node = data
            parts = key.strip().split(".")
            for p in parts[:-1]:
                if not isinstance(node.get(p), dict):
                    raise ConfigError(f"unknown config key {key.strip()!r}")
                node = node[p]
            if parts[-1] not in node:
                raise ConfigError(f"unknown config key {key.strip()!r}")
            node[parts[-1]] = value
        return Config.from_dict(data)

    # ----------------------------------------------------------- validation
    def validate(self) -> None:
        """Check ranges and the consistency of values; raise ConfigError naming the key."""
        _check_ranges(self, "")
        for name in ("coarse", "fine") + (("coarser",) if "coarser" in self.coding.active else ()):
            s: ScaleConfig = getattr(self.coding, name)
            key = f"coding.{name}"
            if s.window > min(self.camera.width, self.camera.height):
                raise ConfigError(f"{key}.window = {s.window} is larger than the "
                                  f"{self.camera.width}x{self.camera.height} image")
            if s.window % (1 << s.pyramid_levels):
                raise ConfigError(f"{key}.window = {s.window} is not divisible by 2**pyramid_levels")
            if s.patch > s.reduced:
                raise ConfigError(f"{key}.patch = {s.patch} is larger than the reduced window {s.reduced}")
            if (s.reduced - s.patch) % s.stride:
                raise ConfigError(f"{key}.stride = {s.stride} does not tile the {s.reduced}px window "
                                  f"with {s.patch}px patches")
            if s.n_coefficients > s.dim:
                raise ConfigError(f"{key}.n_coefficients = {s.n_coefficients} exceeds the patch dimension {s.dim}")
        ac = self.actor_critic
        for key in ("pan_actions", "tilt_actions"):
            acts = getattr(ac, key)
            if len(acts) < 2 or not all(isinstance(a, (int, float)) and math.isfinite(a) for a in acts):
                raise ConfigError(f"actor_critic.{key} must be a list of at least 2 finite numbers")
        if ac.policy == "gaussian" and ac.gaussian_mean == "mixture" and ac.gaussian_rule != "cacla":
            raise ConfigError("actor_critic.gaussian_mean = 'mixture' learns by CACLA only "
                              "(actor_critic.gaussian_rule = 'cacla')")
        if not ac.sigma_min <= ac.sigma_init <= ac.sigma_max:
            raise ConfigError(f"actor_critic.sigma_init = {ac.sigma_init} is outside [sigma_min, sigma_max] = "
                              f"[{ac.sigma_min}, {ac.sigma_max}]")
        # a plug-in's name: its registry (in the model) checks it when the model is built
        # (pursuit.build.check); here only its form
        for key in PLUGINS:
            value = self.value(key)
            if not (value.isidentifier() or ":" in value):
                raise ConfigError(f"{key} = {value!r} is neither a name nor 'module:name'")
        unknown = set(self.schedule.rates.split("+")) - set(SCHEDULED)
        if unknown:
            raise ConfigError(f"schedule.rates = {self.schedule.rates!r} names {', '.join(sorted(unknown))}: "
                              f"not one of {', '.join(SCHEDULED)}")
        if self.world.textures not in TEXTURE_SETS and not Path(self.world.textures).is_dir():
            raise ConfigError(f"world.textures = {self.world.textures!r} is neither "
                              f"{', '.join(repr(k) for k in TEXTURE_SETS)} nor a folder")

    def value(self, key: str) -> Any:
        """The parameter a dotted key names (``"actor_critic.policy"``)."""
        node = self
        for part in key.split("."):
            node = getattr(node, part)
        return node

    @property
    def max_window(self) -> int:
        """Side of the central region that training must render."""
        return max(getattr(self.coding, s).window for s in self.coding.active)


# ---------------------------------------------------------------- helpers
def _build(cls, data: Any, prefix: str):
    if not isinstance(data, dict):
        raise ConfigError(f"config section {prefix.rstrip('.') or '<root>'} must be a table")
    known = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        if key not in known:
            raise ConfigError(f"unknown config key {prefix + key!r}")
        default = cls().__getattribute__(key)
        if dataclasses.is_dataclass(default):
            kwargs[key] = _build(type(default), value, prefix + key + ".")
        else:
            kwargs[key] = _coerce(value, default, prefix + key)
    return cls(**kwargs)


def _coerce(value: Any, default: Any, key: str):
    """Check a value's type against its default's type."""
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif isinstance(default, str):
        ok = isinstance(value, str)
    elif isinstance(default, tuple):
        ok = isinstance(value, (list, tuple)) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        value = tuple(float(v) for v in value) if ok else value
    else:  # pragma: no cover
        ok = True
    if not ok:
        raise ConfigError(f"config key {key!r} must be of type {type(default).__name__}, "
                          f"got {value!r}")
    return value


def _check_ranges(obj, prefix: str) -> None:
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        key = prefix + f.name
        if dataclasses.is_dataclass(value):
            _check_ranges(value, key + ".")
            continue
        m = f.metadata
        if m.get("choices") and value not in m["choices"]:
            raise ConfigError(f"{key} = {value!r} is not one of {', '.join(map(repr, m['choices']))}")
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if not math.isfinite(value):
                raise ConfigError(f"{key} = {value} is not finite")
            lo, hi = m.get("lo"), m.get("hi")
            if lo is not None and (value < lo or (m.get("lo_open") and value == lo)):
                raise ConfigError(f"{key} = {value} is out of range (must be "
                                  f"{'>' if m.get('lo_open') else '>='} {lo})")
            if hi is not None and value > hi:
                raise ConfigError(f"{key} = {value} is out of range (must be <= {hi})")


def _to_toml(data: dict, prefix: str = "") -> str:
    lines, tables = [], []
    for key, value in data.items():
        if isinstance(value, dict):
            tables.append((key, value))
        else:
            lines.append(f"{key} = {toml_value(value)}")
    out = []
    if lines:
        if prefix:
            out.append(f"[{prefix}]")
        out.extend(lines)
        out.append("")
    for key, value in tables:
        out.append(_to_toml(value, f"{prefix}.{key}" if prefix else key))
    return "\n".join(out)


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return repr(v)


def _leaves(cfg: Config) -> dict[str, tuple[str, str]]:
    """Every leaf parameter of ``cfg``: key -> (value as TOML, help)."""
    rows = {}

    def walk(obj, prefix):
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                walk(value, prefix + f.name + ".")
            else:
                rows[prefix + f.name] = (toml_value(value), f.metadata.get("doc", ""))

    walk(cfg, "")
    return rows


def describe() -> list[tuple[str, str, str]]:
    """(key, default, help) for every leaf parameter, for docs and --help."""
    return [(key, value, doc) for key, (value, doc) in _leaves(Config()).items()]


def differences(a: Config, b: Config) -> list[str]:
    """The dotted keys whose values differ between ``a`` and ``b``, in field order."""
    ours, theirs = _leaves(a), _leaves(b)
    return [key for key, (value, _) in ours.items() if theirs[key][0] != value]


def departures() -> list[tuple[str, str, str, str]]:
    """(key, default, the paper's value, help) of every model parameter whose default is not
    the paper's setup's (the bundled preset ``paper``); ``[training]`` is left out."""
    ours, paper = _leaves(Config()), _leaves(Config.from_toml("paper"))
    return [(key, value, paper[key][0], doc) for key, (value, doc) in ours.items()
            if not key.startswith("training.") and paper[key][0] != value]


def departures_text(indent: str = "") -> str:
    """:func:`departures` as lines of text: ``key = default (the paper: value)``."""
    return "\n".join(f"{indent}{key} = {value} (the paper: {paper})" for key, value, paper, _ in departures())


if Config.__doc__ is not None:                     # None under python -OO
    Config.__doc__ += "\n" + departures_text("    - ") + "\n"
