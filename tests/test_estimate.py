"""`adaptformer benchmark --dry-run`'s wall-time estimate says what it rests on; `--calibrate` scales it
to the machine it runs on."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from adaptformer.evaluation import benchmark as bm
from adaptformer.evaluation.benchmark import estimate

REPO = Path(__file__).resolve().parents[1]
ROWS = ("--rows", "GoToLocalS8N7G2", "GoToObjMazeS4G1", "--methods", "leap", "leap_no_gc", "--planners", "config")


def _dry(tmp_path, capsys, *extra) -> list[str]:
    capsys.readouterr()
    bm.benchmark_main([*ROWS, "--jobs", "2", "--work", str(tmp_path / "work"), "--out", str(tmp_path / "out"),
                       "--dry-run", *extra])
    return capsys.readouterr().out.splitlines()


def _recorded_wall(minutes_scale: float = 1.0) -> float:
    jobs = bm.plan_jobs("1", rows=["GoToLocalS8N7G2", "GoToObjMazeS4G1"], methods=["leap", "leap_no_gc"],
                        planners=["config"], seeds=[0])
    minutes = bm.table_defaults("1")["minutes"]
    groups = bm.scheduler.longest_first(bm.training_groups(jobs), minutes)
    return bm.packed_wall_minutes([minutes_scale * bm.jobs.expected_minutes(s, minutes) for s, _ in groups], 2)


def test_the_dry_run_says_what_its_estimate_rests_on(tmp_path, capsys, monkeypatch):
    """Without --calibrate the estimate is the recorded minutes, and the line says so: where they come
    from, measured how and on what machine, that this machine was not measured, and how to measure it."""
    monkeypatch.chdir(REPO)
    last = _dry(tmp_path, capsys)[-1]
    basis = yaml.safe_load((REPO / "configs" / "benchmark.yaml").read_text())["minutes_basis"]
    assert f"expected wall time ~{_recorded_wall() / 60:.1f} h with --jobs 2 at the recorded speed" in last
    assert (f"(configs/benchmark.yaml minutes: {basis['source']}, {basis['measured']}; not measured on this "
            f"machine: --calibrate scales them to it)") in last
    assert "results/table1.json at commit" in basis["source"] and "2-core CPU" in basis["measured"]


def test_calibrate_scales_the_minutes_by_the_reference_training_timed_here(tmp_path, capsys, monkeypatch):
    """--calibrate trains the reference for two short epochs here and scales every expected minute by
    its second epoch's seconds per batch over the recorded ones (train_seconds / batches)."""
    monkeypatch.chdir(REPO)
    seen = {}

    def fake_fit(cmd, **kw):
        seen["cmd"], seen["threads"] = cmd, kw["env"].get("OMP_NUM_THREADS")
        out = ("epoch 1/2: 15 batches, train/loss 19.2, train/nll 1.35, elapsed 4.0 s\n"
               "epoch 2/2: 15 batches, train/loss 17.4, train/nll 0.98, elapsed 7.0 s\n")
        return subprocess.CompletedProcess(cmd, 0, out, "")

    monkeypatch.setattr(estimate.subprocess, "run", fake_fit)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    last = _dry(tmp_path, capsys, "--calibrate")[-1]
    basis = estimate.read_basis()
    factor = (3.0 / 15) / (basis.train_seconds / basis.batches)
    assert f"expected wall time ~{_recorded_wall(factor) / 60:.1f} h with --jobs 2 on this machine" in last
    assert (f"(the recorded minutes x {factor:.2f}: configs/local.yaml + leap_no_gc trained 15 batches here at "
            f"0.20 s each with ") in last
    assert f"against {basis.train_seconds / basis.batches:.2f} s each recorded" in last
    cmd = seen["cmd"]
    assert cmd[cmd.index("--trainer.max_epochs") + 1] == "2" and "--trainer.limit_val_batches" in cmd
    assert seen["threads"] == str(max(1, (__import__("os").cpu_count() or 1) // 2))  # a lane's threads


def test_a_failed_calibration_or_a_bad_basis_is_one_line(tmp_path, capsys, monkeypatch):
    from adaptformer.cli import main

    monkeypatch.chdir(REPO)
    monkeypatch.setattr(estimate.subprocess, "run",
                        lambda cmd, **kw: subprocess.CompletedProcess(cmd, 2, "", "adaptformer: error: no memory\n"))

    def error(*args) -> str:
        capsys.readouterr()
        with pytest.raises(SystemExit) as e:
            main(["benchmark", *ROWS, "--work", str(tmp_path / "work"), "--out", str(tmp_path / "out"), *args])
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err and err.startswith(("calibrating: ", "adaptformer: error: ")), err
        return err.strip().splitlines()[-1]  # after the calibration's own "calibrating: ..." line

    assert error("--dry-run", "--calibrate").endswith(
        "--calibrate: the reference training failed (no memory); run --dry-run without --calibrate")
    assert error("--calibrate").endswith("--calibrate scales the estimate of --dry-run: add --dry-run")
    cfg = tmp_path / "configs"
    shutil.copytree(REPO / "configs", cfg)
    spec = yaml.safe_load((cfg / "benchmark.yaml").read_text())
    del spec["minutes_basis"]["reference"]
    (cfg / "benchmark.yaml").write_text(yaml.safe_dump(spec))
    monkeypatch.setattr(bm.jobs, "CONFIG_DIR", cfg)
    assert "minutes_basis: no 'reference'" in error("--dry-run")


@pytest.mark.slow
def test_the_reference_batches_are_its_config_and_a_real_calibration_runs(tmp_path, capsys, monkeypatch):
    """The recorded reference's batches are its config's epochs times its batches per epoch, and a real
    calibration (the reference's dataset generated into a temporary folder, removed after) gives a factor."""
    from adaptformer.data.datamodule import AdaptformerDataModule

    monkeypatch.chdir(REPO)
    monkeypatch.setenv("ADAPTFORMER_DATA", str(tmp_path / "data"))
    basis = estimate.read_basis()
    row = yaml.safe_load((REPO / "configs" / f"{basis.config}.yaml").read_text())
    data = {k: v for k, v in row["data"].items() if k in ("env", "episodes", "expert", "horizon", "batch_size")}
    dm = AdaptformerDataModule(**data, data_root=str(tmp_path / "data"))
    dm.prepare_data()
    dm.setup("fit")
    assert basis.batches == row["trainer"]["max_epochs"] * len(dm.train_dataloader())
    shutil.rmtree(tmp_path / "data")
    calibration = estimate.calibrate(basis, lanes=2, batches=3)
    assert calibration.factor > 0 and calibration.batches == 3
    assert not (tmp_path / "data").exists()  # the calibration wrote its dataset elsewhere
