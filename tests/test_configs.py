"""The shipped configs (adaptformer/configs.py): found from the package, not from the current folder,
and carried by a wheel as package data."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import yaml

from adaptformer import configs
from adaptformer.evaluation import benchmark as bm

REPO = Path(__file__).resolve().parents[1]


def _text_digest(*names: str) -> str:
    """TrainSpec.digest as it always was: the sha1 of the files' bytes, each followed by a NUL."""
    h = hashlib.sha1()
    for name in names:
        h.update((REPO / "configs" / name).read_bytes() + b"\0")
    return h.hexdigest()[:8]


def test_the_presets_and_tables_load_from_another_folder(tmp_path, monkeypatch, capsys):
    """From a folder without configs/, the planner presets, benchmark.yaml's table settings, the row
    configs and overlays are the checkout's; their digests are those of the same text."""
    monkeypatch.chdir(tmp_path)
    assert configs.config_dir() == REPO / "configs" == bm.jobs.CONFIG_DIR
    assert bm.planner_presets() == ("config", "extended", "paper")
    for name in ("paper", "extended"):
        text = (REPO / "configs" / "planners" / f"{name}.yaml").read_text()
        assert bm.planner_preset(name) == (yaml.safe_load(text) or {})
    with pytest.raises(bm.BenchmarkError) as err:
        bm.planner_preset("nope")
    assert "valid presets: config, extended, paper" in str(err.value) and "\n" not in str(err.value)
    table = yaml.safe_load((REPO / "configs" / "benchmark.yaml").read_text())["tables"]["1"]
    assert bm.table_defaults("1")["planners"] == table["planners"]
    jobs = bm.plan_jobs("2", rows=["GoToSeqS5R2"], methods=["no_entropy"])  # the table's planners and seeds
    assert jobs and all(j.train.row_config == REPO / "configs" / "seq.yaml" for j in jobs)
    assert bm.TrainSpec("maze", "leap").digest() == _text_digest("maze.yaml", "methods/leap.yaml")
    assert bm.TrainSpec("seq", "no_entropy").digest() == _text_digest("seq.yaml", "ablations/no_entropy.yaml")
    assert bm.TrainSpec("maze", "disc_plan").digest() == _text_digest("maze.yaml", "variants/disc_plan.yaml")
    # a dry run of the benchmark plans from here: the configs are named by their whole path
    bm.benchmark_main(["--table", "1", "--rows", "GoToObjMazeS4G1", "--methods", "leap", "--planners", "paper",
                       "--work", str(tmp_path / "work"), "--out", str(tmp_path / "out"), "--dry-run"])
    train = [line for line in capsys.readouterr().out.splitlines() if line.startswith("train ")]
    assert train and train[0].startswith(f"train {REPO / 'configs' / 'maze.yaml'} + "
                                         f"{REPO / 'configs' / 'methods' / 'leap.yaml'}")
    assert not (tmp_path / "work").exists()


def test_paths_are_shown_as_before_from_the_repository_root(monkeypatch):
    monkeypatch.chdir(REPO)
    assert configs.shown(bm.TrainSpec("maze", "leap").row_config) == "configs/maze.yaml"
    assert configs.shown(bm.TrainSpec("maze", "no_gc").overlay) == "configs/ablations/no_gc.yaml"
    assert configs.shown("/elsewhere/x.yaml") == "/elsewhere/x.yaml"


def test_a_wheels_copy_is_preferred_and_a_missing_folder_is_one_line(tmp_path, monkeypatch):
    shipped = tmp_path / "_configs"
    shutil.copytree(REPO / "configs", shipped)
    monkeypatch.setattr(configs, "SHIPPED", shipped)
    assert configs.config_dir() == shipped and configs.config_path("planners", "paper.yaml").is_file()
    assert configs.fit_config("maze") == shipped / "maze.yaml"  # `fit --config maze`: the wheel's copy
    assert configs.fit_config("methods/leap.yaml") == shipped / "methods" / "leap.yaml"
    monkeypatch.setattr(configs, "SHIPPED", tmp_path / "none")
    monkeypatch.setattr(configs, "CHECKOUT", tmp_path / "gone")
    monkeypatch.setattr(bm.jobs, "CONFIG_DIR", configs.config_dir())
    for call in (lambda: bm.planner_preset("paper"), lambda: bm.table_defaults("1"),
                 lambda: bm.TrainSpec("maze", "leap").digest()):
        with pytest.raises(bm.BenchmarkError) as err:
            call()
        assert "\n" not in str(err.value) and "reinstall adaptformer" in str(err.value), str(err.value)


def test_a_wheel_carries_the_configs_where_config_dir_finds_them(tmp_path):
    """The wheel built from the project (setup.py + pyproject.toml) holds configs/**/*.yaml as
    adaptformer/_configs/, and config_dir() of that install (here: the wheel's files unpacked, run
    without site-packages) is that copy."""
    pytest.importorskip("setuptools", minversion="77")  # the build requirement (built here without isolation)
    src = tmp_path / "src"
    for name in ("adaptformer", "plugins", "configs"):
        shutil.copytree(REPO / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("setup.py", "pyproject.toml", "README.md"):
        shutil.copy(REPO / name, src / name)
    out = tmp_path / "wheel"
    code = f"from setuptools import build_meta; print(build_meta.build_wheel({str(out)!r}))"
    build = subprocess.run([sys.executable, "-c", code], cwd=src, capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stderr[-2000:]
    wheel = out / build.stdout.strip().splitlines()[-1]
    names = set(zipfile.ZipFile(wheel).namelist())
    want = {f"adaptformer/_configs/{p.relative_to(REPO / 'configs').as_posix()}"
            for p in (REPO / "configs").rglob("*.yaml")}
    assert want and want <= names
    assert "adaptformer/configs.py" in names and not any(n.startswith("configs/") for n in names)
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    code = "from adaptformer.configs import config_dir; print(config_dir())"
    probe = subprocess.run([sys.executable, "-S", "-c", code], cwd=tmp_path, capture_output=True, text=True,
                           timeout=60, env={**os.environ, "PYTHONPATH": str(site)})
    assert probe.returncode == 0, probe.stderr
    assert Path(probe.stdout.strip()) == site / "adaptformer" / "_configs"
