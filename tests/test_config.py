import tomllib
from pathlib import Path

import pytest

from pursuit.config import Config, ConfigError, describe


def test_the_paper_and_the_defaults():
    paper = Config.from_toml("paper")
    assert paper.coding.fine.n_patches == 81 and paper.coding.coarse.n_patches == 81
    assert paper.coding.fine.dim == 128 and paper.coding.fine.n_bases == 288
    assert paper.actor_critic.gamma == 0.3 and paper.actor_critic.temperature == 1.0
    assert paper.actor_critic.pan_actions == (-32, -16, -8, -4, 0, 4, 8, 16, 32)
    assert paper.actor_critic.tilt_actions == (-24, -16, -8, -4, 0, 4, 8, 16, 24)
    assert not paper.jumps.efference_copy and paper.training.iterations == 1_000_000
    # the defaults: the paper's model with a third, coarser scale, half the actor's step, finer
    # actions, the eye's resets told, a Gaussian residual beside the softmax, overlapping fine
    # patches, the bases' and the actor's rates annealed from 50k and a slip sense calibrated when
    # the training completes, nothing else
    cfg = Config()
    assert cfg.sense.calibrate and not paper.sense.calibrate
    assert cfg.coding.active == ("coarser", "coarse", "fine") and cfg.actor_critic.alpha_p == 0.2
    assert cfg.actor_critic.policy == "softmax_gaussian"
    assert cfg.actor_critic.pan_actions == (-32, -16, -8, -4, -2, -1, 0, 1, 2, 4, 8, 16, 32)
    assert cfg.actor_critic.tilt_actions == (-24, -16, -8, -4, -2, -1, 0, 1, 2, 4, 8, 16, 24)
    assert cfg.jumps.efference_copy and cfg.coding.fine.stride == 4 and cfg.coding.fine.n_patches == 289
    assert cfg.schedule.start == 50_000 and paper.schedule.start == 0
    assert cfg.override(['coding.scales="coarse+fine"', "coding.fine.stride=8", "actor_critic.alpha_p=0.4",
                         "actor_critic.pan_actions=[-32, -16, -8, -4, 0, 4, 8, 16, 32]",
                         "actor_critic.tilt_actions=[-24, -16, -8, -4, 0, 4, 8, 16, 24]",
                         "jumps.efference_copy=false", 'actor_critic.policy="softmax"',
                         "sense.calibrate=false", "schedule.start=0"]) == paper


def test_toml_round_trip(tmp_path):
    cfg = Config().override(["training.seed=7", "coding.fine.eta=0.2", "world.textures='test'"])
    path = tmp_path / "c.toml"
    path.write_text(cfg.to_toml())
    assert Config.from_toml(path) == cfg


@pytest.mark.parametrize("data, match", [
    ({"training": {"iteratons": 5}}, "training.iteratons"),
    ({"nonsense": 1}, "'nonsense'"),
    ({"training": {"iterations": "many"}}, "training.iterations"),
    ({"actor_critic": {"gamma": 1.5}}, "actor_critic.gamma"),
    ({"actor_critic": {"temperature": 0.0}}, "actor_critic.temperature"),
    ({"coding": {"fine": {"window": 400}}}, "coding.fine.window"),
    ({"coding": {"coarse": {"stride": 3}}}, "coding.coarse.stride"),
    ({"coding": {"scales": "both"}}, "coding.scales"),
    ({"world": {"textures": "/no/such/folder"}}, "world.textures"),
    ({"actor_critic": {"pan_actions": [1.0]}}, "actor_critic.pan_actions"),
    ({"eye": {"max_pan_velocity": float("nan")}}, "eye.max_pan_velocity"),
    ({"actor_critic": {"policy": "be ta"}}, "actor_critic.policy"),
    ({"actor_critic": {"sigma_init": 20.0}}, "actor_critic.sigma_init"),
    ({"actor_critic": {"policy": "gaussian", "gaussian_mean": "mixture", "gaussian_rule": "natural"}},
     "actor_critic.gaussian_mean"),
])
def test_bad_values_name_the_key(data, match):
    with pytest.raises(ConfigError, match=match):
        Config.from_dict(data)


@pytest.mark.parametrize("key, value", [("actor_critic.policy", "beta"), ("actor_critic.reward", "speed"),
                                        ("coding.basis_rule", "hebbian")])
def test_a_name_no_registry_holds_is_refused_when_the_model_is_built(key, value):
    """The config checks a plug-in's form; its registry, in the model, its name (pursuit.build.check)."""
    from pursuit.build import check

    cfg = Config().override([f"{key}={value}"])
    with pytest.raises(ConfigError, match=f"{key} = '{value}' is neither"):
        check(cfg)


def test_bad_toml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[training\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        Config.from_toml(bad)
    with pytest.raises(ConfigError, match="does not exist"):
        Config.from_toml(tmp_path / "none.toml")


def test_override_errors():
    with pytest.raises(ConfigError, match="section.key=value"):
        Config().override(["training.seed"])
    with pytest.raises(ConfigError, match="training.sed"):
        Config().override(["training.sed=1"])


def test_every_parameter_is_documented():
    rows = describe()
    assert len(rows) > 40
    assert all(doc for _, _, doc in rows)


def test_the_papers_setup_is_bundled_and_spelled_out(tmp_path, monkeypatch):
    from pursuit.experiments.reproduce.plan import VARIANTS

    paper = Config.from_toml("paper")
    # every model parameter is in the file (only [training] is left to the defaults) ...
    text = (Path(__import__("pursuit").__file__).parent / "presets" / "paper.toml").read_text()
    data = tomllib.loads(text)
    assert set(data) == set(Config().to_dict()) - {"training"}
    for section, keys in data.items():
        assert set(keys) == set(Config().to_dict()[section])
    # ... and it is the paper's discrete model, the beyond table's baseline row
    assert VARIANTS["discrete"][1] == ()
    assert paper.actor_critic.policy == "softmax" and not paper.jumps.efference_copy
    # a file of that name in the working directory is read instead
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper").write_text("[world]\ndt = 0.05\n")
    assert Config.from_toml("paper").world.dt == 0.05


def test_the_coarser_scale_is_checked_only_when_it_takes_part():
    small = ["camera.width=160", "camera.height=120", "coding.coarse.window=96"]
    Config().override([*small, 'coding.scales="coarse+fine"'])   # the 192 px coarser window is not used
    with pytest.raises(ConfigError, match="coding.coarser.window = 192 is larger than the 160x120 image"):
        Config().override([*small, 'coding.scales="coarser+coarse+fine"'])
    cfg = Config().override(['coding.scales="coarser+coarse+fine"'])
    assert cfg.coding.active == ("coarser", "coarse", "fine") and cfg.max_window == 192


def test_the_departures_from_the_paper_are_listed_once_from_the_fields():
    from pursuit.cli import _parser
    from pursuit.config import departures

    keys = [k for k, _, _, _ in departures()]
    assert keys == ["coding.fine.stride", "coding.scales", "actor_critic.alpha_p", "actor_critic.policy",
                    "actor_critic.pan_actions", "actor_critic.tilt_actions", "jumps.efference_copy",
                    "sense.calibrate", "schedule.start"]
    paper = Config.from_toml("paper").override([f"{k}={v}" for k, v, _, _ in departures()])
    assert paper.to_dict() | {"training": None} == Config().to_dict() | {"training": None}
    train_help = next(a for a in _parser()._subparsers._group_actions[0].choices.items() if a[0] == "train")[1]
    for key, value, was, _ in departures():
        line = f"{key} = {value} (the paper: {was})"
        assert line in Config.__doc__ and line in train_help.format_help()


def test_the_plug_in_keys_list_their_registries_names_in_the_help():
    from pursuit.build import registered
    from pursuit.cli import _parameters
    from pursuit.config import PLUGINS
    from pursuit.model.policies import POLICIES

    assert set(registered()) == set(PLUGINS) and registered()["actor_critic.policy"] == tuple(POLICIES)
    text = _parameters()
    for key, names in registered().items():
        line = next(l for l in text.splitlines() if l.strip().startswith(key + " "))
        assert line.endswith(f"[registered: {', '.join(names)}]"), line


def test_a_saved_config_without_a_later_section_keeps_the_values_it_trained_with():
    """A run saved before [schedule] existed trained with constant rates: resumed, branched or
    tested, it stays that run, whatever today's default."""
    saved = Config().to_dict()
    del saved["schedule"]
    assert Config().schedule.start > 0
    assert Config.from_saved(saved).schedule.start == 0
    assert Config.from_saved(Config().to_dict()) == Config()      # a section it has is its own


def test_the_reproduce_presets_default_is_pursuit_trains():
    from pursuit.experiments.reproduce.plan import BASE, DEFAULT

    ours = Config.from_toml(BASE).override(list(DEFAULT)).to_dict()
    want = Config().to_dict()
    for section in ("training", "sense"):          # set per run by the presets
        ours.pop(section), want.pop(section)
    assert ours == want
