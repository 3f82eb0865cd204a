"""The runs a reproduction needs: presets, run specifications, where each run lives."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ...config import Config

ANGLES = (30, 90)               # the perturbations of §3.2.3, deg

# the default trained on adapting: its training MAE over 100 measurements (1,000 iterations), so that
# the curve resolves the first thousands of iterations after a change
ADAPT_WINDOW = "training.mae_window=100"

# The changes of the body (docs/body.md): name -> (what it is, the config that makes it)
BODY_CHANGES = {
    "zoom_out": ("focal length x0.5", ("body.focal_scale=0.5",)),
    "zoom_in": ("focal length x2", ("body.focal_scale=2.0",)),
    "barrel": ("barrel lens, k1 = -0.2", ("body.lens_k1=-0.2",)),
    "weak_pan": ("pan motor gain x0.5", ("body.pan_gain=0.5",)),
    "strong_pan": ("pan motor gain x2", ("body.pan_gain=2.0",)),
    "inverted_pan": ("pan motor wired backwards (gain -1)", ("body.pan_gain=-1.0",)),
    "swapped": ("pan and tilt motors swapped", ("body.swap_axes=true",)),
}

# the default trained on adapting: with its body unchanged (the control) and through each change,
# the motors' first (the order they train in)
ADAPT_CHANGES = {"unchanged": (), **{name: BODY_CHANGES[name][1] for name in (
    "inverted_pan", "swapped", "strong_pan", "weak_pan", "zoom_in", "zoom_out", "barrel")}}

# Every run of a reproduction starts from the paper's setup (src/pursuit/presets/paper.toml),
# whatever pursuit train's defaults are; a run's overrides change it from there.
BASE = "paper"

# The rows of the table beyond the paper (docs/beyond.md): name -> (what it is, its changes
# to the paper's setup). Jump handling is the efference copy of the eye's resets; the learned
# new-scene detector is left out: it cost more than it saved (docs/jumps.md).
GAUSSIAN = ('actor_critic.policy="gaussian"', 'actor_critic.gaussian_mean="mixture"',
            'actor_critic.gaussian_rule="cacla"')
FINE_ACTIONS = ("actor_critic.pan_actions=[-32.0, -16.0, -8.0, -4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0]",
                "actor_critic.tilt_actions=[-24.0, -16.0, -8.0, -4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 24.0]")
TOLD = ("jumps.efference_copy=true",)
THREE = ('coding.scales="coarser+coarse+fine"', "actor_critic.alpha_p=0.2")
DISCRETE = (*THREE, *FINE_ACTIONS, *TOLD)     # pursuit train's defaults with the paper's softmax
RESIDUAL = ('actor_critic.policy="softmax_gaussian"',)
OVERLAP = ("coding.fine.stride=4",)           # 289 overlapping fine patches instead of the paper's 81
SCHEDULE = ("schedule.start=50000",)          # the bases' and the actor's rates annealed from 50,000
DEFAULT = (*OVERLAP, *RESIDUAL, *DISCRETE, *SCHEDULE)   # pursuit train's defaults, as changes of the paper's setup
VARIANTS = {
    "discrete": ("discrete (the paper's softmax)", ()),
    "discrete_jumps": ("discrete + the eye's resets told (efference copy)", TOLD),
    "fine_jumps": ("discrete, finer actions (+-1, +-2 deg/s) + resets told", (*FINE_ACTIONS, *TOLD)),
    "three_fine_jumps": ("three scales + actor step 0.2 + finer actions + resets told", DISCRETE),
    "continuous": ("continuous (Gaussian, mixture mean, CACLA)", GAUSSIAN),
    "continuous_jumps": ("continuous + the eye's resets told", (*GAUSSIAN, *TOLD)),
    "continuous_three_fine_jumps": ("continuous (softmax + Gaussian residual), three scales + actor step 0.2 + "
                                    "finer actions + resets told",
                                    (*RESIDUAL, *DISCRETE)),
    "continuous_three_fine_jumps_overlap": ("continuous (softmax + Gaussian residual), three scales + actor step "
                                            "0.2 + finer actions + resets told + overlapping fine patches",
                                            (*OVERLAP, *RESIDUAL, *DISCRETE)),
    "continuous_three_fine_jumps_overlap_annealed": ("the same + the bases' and the actor's rates annealed "
                                                     "from 50k", DEFAULT),
}


@dataclass(frozen=True)
class Preset:
    """The lengths of one reproduction."""

    name: str
    iterations: int             # the nominal training (paper: 1M)
    perturbed_iterations: int   # where a perturbed run stops (paper: 1.5M)
    trials: int                 # seeds of the two-scale model and of each perturbation (paper: 4)
    sequences: int              # test sequences (paper: 200)
    curve_every: int            # snapshot interval of the Fig. 8 learning curves
    speeds: tuple = tuple(range(0, 41, 5))   # object speeds of Fig. 7, deg/s
    checkpoint_every: int = 50_000
    description: str = ""
    kind: str = "paper"         # "paper": the paper's figures; "body": the self-calibration tests;
                                # "beyond": the table beyond the paper (VARIANTS)
    curve_sequences: int = 0    # "beyond": test sequences of each snapshot of the learning curves
    adapt_frames: tuple = (2000, 5000, 500)   # "body": frames before and after a change made while a
                                              # model adapts at test (docs/body.md), and the window
    adapt_sequences: int = 1000  # "body": test sequences of the unchanged-body check, adapting and not
    adapt_training: int = 20_000  # "body": iterations the default trains on after each change, adapting
                                  # (training.adapt)


PRESETS = {
    "smoke": Preset("smoke", 2_000, 3_000, 2, 6, 1_000, (0, 20, 40), 1_000,
                    "a smoke test of the whole pipeline (seconds of training; numbers meaningless)"),
    "quick": Preset("quick", 120_000, 180_000, 2, 60, 20_000, checkpoint_every=20_000,
                    description="every figure in about 8 minutes on 2 cores; short trainings, "
                                "so the errors stay well above the paper's"),
    "paper": Preset("paper", 1_000_000, 1_500_000, 4, 200, 100_000,
                    description="the paper's lengths: 1M iterations, 4 trials to 1.5M, 200 test sequences"),
    "body": Preset("body", 1_000_000, 1_200_000, 4, 200, 100_000,
                   description="self-calibration: the body changed after 1M iterations (7 ways, 4 trials), "
                               "training continued to 1.2M, against a calibrated servo", kind="body"),
    "body-smoke": Preset("body-smoke", 2_000, 3_000, 2, 6, 1_000, (0, 20, 40), 1_000,
                         "a smoke test of the body pipeline (numbers meaningless)", kind="body",
                         adapt_frames=(100, 200, 100), adapt_sequences=10, adapt_training=500),
    "beyond": Preset("beyond", 1_000_000, 1_000_000, 4, 1_000, 100_000, checkpoint_every=50_000,
                     description="beyond the paper: discrete and continuous policies, with and without the eye's "
                                 "resets told, 4 trials of 1M iterations, 1,000 test sequences, paper-strict beside "
                                 "each, against a calibrated servo", kind="beyond", curve_sequences=200),
    "beyond-quick": Preset("beyond-quick", 200_000, 200_000, 4, 200, 25_000, checkpoint_every=25_000,
                           description="the table beyond the paper at 200,000 iterations (the 'faster learning' "
                                       "horizon), 4 trials, 200 test sequences", kind="beyond",
                           curve_sequences=100),
    "beyond-smoke": Preset("beyond-smoke", 1_000, 1_000, 1, 4, 500, (0, 40), 500,
                           "a smoke test of the beyond pipeline (numbers meaningless)", kind="beyond",
                           curve_sequences=2),
}


@dataclass(frozen=True)
class RunSpec:
    """One training run of the reproduction."""

    name: str                                   # e.g. "two_scale/seed0"
    seed: int
    iterations: int
    overrides: tuple = ()                       # --set style "key=value" pairs
    parent: str | None = None                   # branched from this run's final model
    snapshot_every: int = 0

    def config(self, preset: Preset, threads: int) -> Config:
        sets = [f"training.seed={self.seed}", f"training.iterations={self.iterations}",
                f"training.snapshot_every={self.snapshot_every or preset.checkpoint_every}",
                f"training.checkpoint_every={preset.checkpoint_every}", f"training.threads={threads}",
                *self.overrides]
        return Config.from_toml(BASE).override(sets)


def plan(preset: Preset) -> list[RunSpec]:
    """The runs a preset needs, parents before their branches."""
    runs = [RunSpec(f"two_scale/seed{s}", s, preset.iterations,
                    snapshot_every=preset.curve_every if s == 0 else 0) for s in range(preset.trials)]
    if preset.kind == "beyond":     # every variant, every trial, each with its learning curve
        return [RunSpec(f"{name}/seed{s}", s, preset.iterations, sets, snapshot_every=preset.curve_every)
                for name, (_, sets) in VARIANTS.items() for s in range(preset.trials)]
    if preset.kind == "body":
        # pursuit train's default, with its senses (for the changes made while a model adapts at
        # test), and trained on through each change, adapting; then the paper's model trained on
        # through each change from the end of its nominal training
        return [RunSpec(f"default/seed{s}", s, preset.iterations, (*DEFAULT, "sense.calibrate=true"))
                for s in range(preset.trials)] \
            + [RunSpec(f"body_adapt/{name}/seed{s}", s, preset.iterations + preset.adapt_training,
                       (*DEFAULT, "sense.calibrate=true", "training.adapt=true", ADAPT_WINDOW, *sets,
                        f"body.change_at={preset.iterations}"), parent=f"default/seed{s}")
               for name, sets in ADAPT_CHANGES.items() for s in range(preset.trials)] \
            + runs + [RunSpec(f"body/{name}/seed{s}", s, preset.perturbed_iterations,
                              (*sets, f"body.change_at={preset.iterations}"), parent=f"two_scale/seed{s}")
                      for name, (_, sets) in BODY_CHANGES.items() for s in range(preset.trials)]
    runs += [RunSpec(f"{scale}/seed0", 0, preset.iterations, (f'coding.scales="{scale}"',),
                     snapshot_every=preset.curve_every) for scale in ("fine", "coarse")]
    runs += [RunSpec(f"rot{a}/seed{s}", s, preset.perturbed_iterations, (f"world.rotation={a}",),
                     parent=f"two_scale/seed{s}") for a in ANGLES for s in range(preset.trials)]
    return runs


def run_dir(out: Path, name: str) -> Path:
    return out / "runs" / name
