import json

from pursuit.store import provenance
from pursuit.training import train


def test_run_directory_records_the_machine_and_versions(small_cfg, texture, tmp_path):
    train(small_cfg.override(["training.iterations=50"]), tmp_path, progress=False, textures=[texture])
    runs = json.loads((tmp_path / "environment.json").read_text())["runs"]
    assert len(runs) == 1 and runs[0]["from_iteration"] == 0
    env = runs[0]
    assert env["cpu"]["model"] and env["cpu"]["numba_target"]
    assert set(env["packages"]) >= {"python", "pursuit", "numpy", "scipy", "numba", "llvmlite", "opencv"}
    assert env["blas"] and all(b["version"] and b["kernels"] for b in env["blas"])
    assert provenance.differences(env, provenance.environment()) == []


def test_resume_elsewhere_is_recorded_and_said(small_cfg, texture, tmp_path, capsys):
    train(small_cfg.override(["training.iterations=50"]), tmp_path, progress=False, textures=[texture])
    train(small_cfg.override(["training.iterations=100"]), tmp_path, progress=False, textures=[texture])
    assert "another machine" not in capsys.readouterr().err             # same machine: one entry
    path = tmp_path / "environment.json"
    assert len(json.loads(path.read_text())["runs"]) == 1
    doc = json.loads(path.read_text())                                  # as if trained elsewhere so far
    doc["runs"][0]["packages"]["numpy"] = "1.26.0"
    doc["runs"][0]["cpu"]["numba_target"] = "another-cpu"   # not this host, whatever it is
    path.write_text(json.dumps(doc))
    train(small_cfg.override(["training.iterations=150"]), tmp_path, progress=False, textures=[texture])
    err = capsys.readouterr().err
    assert "numpy 1.26.0 ->" in err and "numba target another-cpu ->" in err and "not bit for bit" in err
    runs = json.loads(path.read_text())["runs"]
    assert [r["from_iteration"] for r in runs] == [0, 100]


def test_an_unreadable_record_is_started_afresh(small_cfg, texture, tmp_path):
    train(small_cfg.override(["training.iterations=50"]), tmp_path, progress=False, textures=[texture])
    (tmp_path / "environment.json").write_text("{not json")
    train(small_cfg.override(["training.iterations=100"]), tmp_path, progress=False, textures=[texture])
    runs = json.loads((tmp_path / "environment.json").read_text())["runs"]
    assert [r["from_iteration"] for r in runs] == [50]


def test_differences_name_what_bears_on_the_arithmetic():
    a = provenance.environment()
    b = json.loads(json.dumps(a))
    b["platform"] = "another kernel"                      # no bearing
    assert provenance.differences(a, b) == []
    b["blas"][0]["kernels"] = "NotAKernel"
    b["knobs"] = {"OPENBLAS_CORETYPE": "NotAKernel"}
    b["cpu"]["model"] = "Test CPU 9000"
    found = provenance.differences(a, b)
    assert any(d.startswith("CPU ") and "Test CPU 9000" in d for d in found)
    assert any(d.startswith("BLAS") and "NotAKernel" in d for d in found)
    assert any("OPENBLAS_CORETYPE" in d for d in found)


def test_the_environment_names_the_source_commit_where_it_is_a_checkout():
    from pursuit.store.provenance import environment

    source = environment()["source"]
    if source is not None:                  # a git checkout (an installed wheel records None)
        assert len(source["commit"]) == 40 and isinstance(source["modified"], bool)
        assert provenance.differences(environment(), dict(environment(), source=None)) == []   # not arithmetic
