"""The command line's configs: shipped configs by name from any folder (`adaptformer fit --config maze`),
one line for a retired model option (on the command line, in a config, in a checkpoint's
hyperparameters), and `adaptformer test --planner` dotted keys setting one entry."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
import torch
import yaml

from conftest import PYTHON, checkpoint_callback, run_cli as _cli, tiny_config, write_config

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"


def _run(argv, cwd, timeout=120):
    """`adaptformer ARGV` in a subprocess started in ``cwd``."""
    return subprocess.run([PYTHON, "-c", "from adaptformer.cli import main; main()", *argv], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("adaptformer: error: "), err
    return lines[0]


# ------------------------------------------------------------------ shipped configs by name
def test_fit_config_names_the_shipped_row_configs_and_overlays():
    from adaptformer import configs

    rows, overlays = configs.fit_config_names()
    assert rows == ["keycorridor", "local", "maze", "multiroom", "seq"]  # benchmark.yaml is no fit config
    assert {"methods/leap", "ablations/no_entropy", "variants/entropy_policy"} <= set(overlays)
    assert not any(name.startswith("planners/") for name in overlays)
    for value in ("maze", "maze.yaml", "configs/maze.yaml", "./maze.yml"):
        assert configs.fit_config(value) == CONFIGS / "maze.yaml"
    assert configs.fit_config("methods/leap") == CONFIGS / "methods" / "leap.yaml"
    assert configs.fit_config("variants/entropy_policy.yaml") == CONFIGS / "variants" / "entropy_policy.yaml"
    for value in ("mazee", "planners/paper", "benchmark", "leap", "../setup", ""):
        assert configs.fit_config(value) is None, value
    line = configs.unknown_fit_config("mazee")
    assert "\n" not in line and "did you mean maze?" in line and "methods/NAME" in line and "path" in line
    assert "adaptformer test --preset paper" in configs.unknown_fit_config("planners/paper")


def test_an_existing_path_is_used_as_it_is(tmp_path, monkeypatch):
    """A --config value that is a file here wins over a shipped config of that name; a config's text
    and the other options are left alone; both spellings of the flag are rewritten."""
    from adaptformer.cli import _resolve_configs

    monkeypatch.chdir(tmp_path)
    (tmp_path / "maze").write_text("model: {d_model: 32}\n")
    argv = ["fit", "--config", "maze", "--config=methods/leap", "-c", "variants/value_map", "--config",
            "{model: {d_model: 16}}", "--model.d_model", "maze"]
    assert _resolve_configs(argv) == [
        "fit", "--config", "maze", f"--config={CONFIGS / 'methods' / 'leap.yaml'}", "-c",
        str(CONFIGS / "variants" / "value_map.yaml"), "--config", "{model: {d_model: 16}}", "--model.d_model", "maze"]


def test_fit_takes_shipped_configs_by_name_from_any_folder(tmp_path):
    """From a folder without configs/, `--config maze` and an overlay by name print the same config as
    the files' paths do; a name that is neither a file nor a shipped config is one line."""
    by_path = _run(["fit", "--config", str(CONFIGS / "maze.yaml"), "--config", str(CONFIGS / "methods" / "leap.yaml"),
                    "--print_config"], cwd=tmp_path)
    assert by_path.returncode == 0, by_path.stderr[-2000:]
    by_name = _run(["fit", "--config", "maze", "--config=methods/leap", "--print_config"], cwd=tmp_path)
    assert by_name.returncode == 0, by_name.stderr[-2000:]
    assert by_name.stdout == by_path.stdout
    cfg = yaml.safe_load(by_name.stdout)
    assert cfg["data"]["env"] == "GoToObjMazeS4" and cfg["model"]["goal_source"] == "oracle"  # LEAP's
    plain = _run(["fit", "--config", "maze.yaml", "--print_config"], cwd=tmp_path)
    assert plain.returncode == 0 and yaml.safe_load(plain.stdout)["model"]["goal_source"] == "augmentation"
    bad = _run(["fit", "--config", "mazee", "--print_config"], cwd=tmp_path)
    line = _one_line(bad.stderr)
    assert bad.returncode == 2 and "--config mazee" in line and "did you mean maze?" in line
    assert "keycorridor, local, maze, multiroom, seq" in line and "a path to a YAML file" in line
    assert not (tmp_path / "runs").exists()  # nothing written


def test_validate_takes_a_shipped_config_by_name(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, _, err = _cli(["validate", "--config", "nope/none", "--ckpt_path", "x.ckpt"], capsys)
    assert code == 2 and "--config nope/none: no such file" in _one_line(err)


# ------------------------------------------------------------------ retired model options
OLD_DEFAULTS = {"value_iteration_kind": "vin", "value_features": "values", "value_move_supervision": 0.0}


def test_a_retired_option_on_the_command_line_is_one_line(tmp_path, monkeypatch, capsys):
    from adaptformer.training.retired import LAST_COMMIT

    monkeypatch.chdir(tmp_path)
    for extra in (["--model.value_iteration_kind", "vin"], ["--model.value_iteration_kind=vin"]):
        code, _, err = _cli(["fit", "--config", "maze", *extra, "--print_config"], capsys)
        line = _one_line(err)
        assert code == 2 and "model.value_iteration_kind='vin' is retired" in line, line
        assert "docs/retired.md" in line and f"git checkout {LAST_COMMIT}" in line
        assert "remove it from the command line" in line and "unrecognized" not in line
    code, _, err = _cli(["validate", "--config", "maze", "--model", "{value_move_supervision: 1}"], capsys)
    line = _one_line(err)
    assert code == 2 and "model.value_move_supervision=1 is retired" in line and LAST_COMMIT in line
    code, _, err = _cli(["fit", "--config", "maze", "--model.value_iteration_kindd", "vin"], capsys)
    assert code == 2 and "retired" not in _one_line(err)  # any other unknown key: jsonargparse's line


def test_a_retired_option_in_an_old_runs_config_is_one_line(tmp_path, monkeypatch, capsys):
    """An old run's config.yaml (every model option, the retired ones at their old defaults) passed
    back with --config: one line naming each retired option, the file and the last commit reading them."""
    from adaptformer.training.retired import LAST_COMMIT

    monkeypatch.chdir(tmp_path)
    code, out, err = _cli(["fit", "--config", "maze", "--print_config"], capsys)
    assert code == 0, err
    cfg = yaml.safe_load(out)
    cfg["model"].update(OLD_DEFAULTS)
    old = write_config(tmp_path / "run" / "config.yaml", cfg)
    code, _, err = _cli(["fit", f"--config={old}"], capsys)
    line = _one_line(err)
    assert code == 2 and all(f"model.{name}={value!r}" in line for name, value in OLD_DEFAULTS.items()), line
    assert "are retired (no measured gain: docs/retired.md)" in line and f"remove them from {old}" in line
    assert f"commit {LAST_COMMIT}" in line and not (tmp_path / "runs").exists()
    overlay = write_config(tmp_path / "overlay.yaml", {"model": {"value_features": "values"}})
    code, _, err = _cli(["fit", "--config", "maze", "--config", str(overlay), "--print_config"], capsys)
    line = _one_line(err)
    assert code == 2 and line.startswith("adaptformer: error: model.value_features='values' is retired (")
    assert f"remove it from {overlay}" in line


@pytest.mark.slow
def test_validate_reads_an_old_checkpoints_hyperparameters(tmp_path, data_root):
    """`validate --ckpt_path` (LightningCLI reads the checkpoint's hyperparameters into the config) of a
    checkpoint written before the options were retired: their old defaults with the maps off are dropped
    and it validates; a retired setting it used is one line naming the checkpoint and the commit."""
    from adaptformer.training.retired import LAST_COMMIT

    cfg = tiny_config(tmp_path / "run", data_root, logger=False, callbacks=[checkpoint_callback(tmp_path / "ckpt")])
    config = write_config(tmp_path / "tiny.yaml", cfg)
    fit = _run(["fit", "--config", str(config)], cwd=tmp_path, timeout=300)
    assert fit.returncode == 0, fit.stderr[-3000:]
    raw = torch.load(tmp_path / "ckpt" / "last.ckpt", map_location="cpu", weights_only=True)
    for name, retired in (("old", OLD_DEFAULTS), ("used", {**OLD_DEFAULTS, "value_move_supervision": 1.0})):
        torch.save({**raw, "hyper_parameters": {**raw["hyper_parameters"], **retired}}, tmp_path / f"{name}.ckpt")
    proc = _run(["validate", "--config", str(config), "--ckpt_path", str(tmp_path / "old.ckpt")], cwd=tmp_path,
                timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "val/nll" in proc.stdout
    used = tmp_path / "used.ckpt"
    proc = _run(["validate", "--config", str(config), "--ckpt_path", str(used)], cwd=tmp_path, timeout=300)
    line = _one_line(proc.stderr[proc.stderr.find("adaptformer: error:"):])
    assert proc.returncode == 2 and line.startswith(f"adaptformer: error: {used}: model.value_move_supervision=1.0")
    assert "is retired" in line and LAST_COMMIT in line


# ------------------------------------------------------------------ adaptformer test --planner
class _Planned(Exception):
    pass


@pytest.mark.parametrize("preset,base", [
    (None, {"warm_start": {}}),  # the checkpoint's own planner
    ("quick", {"warm_start": {}}),  # a preset without a plugins key: the checkpoint's
    ("paper", {}),  # a preset with one: the preset's
])
def test_a_dotted_planner_key_sets_one_entry(tmp_path, monkeypatch, preset, base):
    """`adaptformer test --planner plugins.X.Y=V` sets that entry over the plug-ins the planner has
    (the checkpoint's, or a preset's where it names them), as probe, benchmark and validation do."""
    from adaptformer.evaluation import protocol
    from adaptformer.evaluation.test_command import test_main

    raw = torch.load(REPO / "tests" / "data" / "maze_tiny.pt", map_location="cpu", weights_only=True)
    raw["hyper_parameters"]["planner"] = {**raw["hyper_parameters"]["planner"], "plugins": {"warm_start": {}}}
    ckpt = tmp_path / "own.pt"
    torch.save(raw, ckpt)
    (tmp_path / "quick.yaml").write_text("iterations: 1\n")
    seen = {}

    def evaluate(planner, *args, **kwargs):
        seen["config"] = planner.config
        raise _Planned

    monkeypatch.setattr(protocol, "evaluate", evaluate)
    flags = [] if preset is None else ["--preset", str(tmp_path / "quick.yaml") if preset == "quick" else preset]
    with pytest.raises(_Planned):
        test_main(["--ckpt", str(ckpt), "--env", "GoToObjMazeS4G2", "--episodes", "1", "--starts", "1",
                   "--no-progress", "--out", str(tmp_path / "out"), *flags,
                   "--planner", "plugins.noop_explore.scope=local", "--planner", "iterations=2"])
    assert seen["config"].plugins == {**base, "noop_explore": {"scope": "local"}}
    assert seen["config"].iterations == 2
    with pytest.raises(_Planned):  # a whole field still replaces it
        test_main(["--ckpt", str(ckpt), "--env", "GoToObjMazeS4G2", "--out", str(tmp_path / "out"), *flags,
                   "--planner", "plugins={noop_explore: {}}"])
    assert seen["config"].plugins == {"noop_explore": {}}
