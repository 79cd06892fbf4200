"""`adaptformer benchmark`: row -> config mapping, filters, output shape, caching/resume, paper values."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from adaptformer.evaluation import benchmark as bm
from adaptformer.evaluation import paper

REPO = Path(__file__).resolve().parents[1]

ENTRY_KEYS = {"env", "method", "stochastic", "success_mean", "success_std", "episodes", "paper",
              "train_seconds", "eval_seconds", "command"}


@pytest.fixture
def fake(monkeypatch, tmp_path):
    """train/evaluate replaced by fakes with fixed numbers that count their calls."""
    monkeypatch.chdir(REPO)
    calls = {"train": [], "eval": [], "presets": []}

    def train(spec, rdir, settings, progress=True):
        calls["train"].append((spec.config, spec.method, spec.demos))
        (rdir / "checkpoints").mkdir(parents=True, exist_ok=True)
        ckpt = rdir / "checkpoints" / "last.ckpt"
        ckpt.write_text("fake")
        info = {"checkpoint": str(ckpt), "checkpoint_kind": "last", "seconds": 12.5, "resumed": False,
                "fit_command": "adaptformer fit"}
        (rdir / "train.json").write_text(json.dumps(info))
        return info

    def evaluate(ckpt, env, stochastic, settings, out_dir, preset=None, progress=True):
        calls["eval"].append((env, Path(ckpt).parent.parent.name, stochastic))
        calls["presets"].append(preset)
        Path(out_dir).mkdir(parents=True, exist_ok=True)  # the episodes' folder, as evaluate writes it
        (Path(out_dir) / "results.json").write_text(json.dumps({"planner": list(settings.planner)}))
        return {"episodes": 250, "groups": 50, "success_mean": 0.5 if not stochastic else 0.25, "success_std": 0.1,
                "spl": 0.4, "stall_rate": 0.05, "mean_length_success": 20.0, "mean_optimal_success": 15.0,
                "length_over_optimal": 1.3, "mean_length": 30.0, "success_episodes": 0.5, "goal_source": "oracle"}

    monkeypatch.setattr(bm.training, "train", train)
    monkeypatch.setattr(bm.runner, "evaluate_checkpoint", evaluate)
    return calls, tmp_path


def _run(tmp, *args):
    """The benchmark on fakes; each row with the checkpoint's own planner and seed 0 unless args say otherwise."""
    own = [] if "--planners" in args else ["--planners", "config"]
    return bm.benchmark_main([*args, *own, "--work", str(tmp / "work"), "--out", str(tmp / "out"), "--no-progress"])


def test_row_config_mapping_and_trainings_shared():
    assert bm.ROW_CONFIG["GoToLocalS8N7G2"] == "local"
    assert {bm.ROW_CONFIG[r] for r in ("GoToObjMazeS4G2", "GoToObjMazeS4G2Close", "GoToObjMazeS4G1")} == {"maze"}
    assert (bm.ROW_CONFIG["GoToSeqS5R2"], bm.ROW_CONFIG["KeyCorridorS3R3"], bm.ROW_CONFIG["MultiRoomN2S4"]) == (
        "seq", "keycorridor", "multiroom")
    for name in set(bm.ROW_CONFIG.values()):
        assert (REPO / "configs" / f"{name}.yaml").exists(), name
    jobs = bm.plan_jobs("1", planners=["config"])
    assert len(jobs) == (7 + 2) * 3  # every row x method, plus the two stochastic rows
    assert len({j.train for j in jobs}) == 5 * 3  # one training per (config, method)
    assert {j.env for j in jobs if j.stochastic} == set(bm.STOCHASTIC_ROWS)
    for j in jobs:
        assert (REPO / j.train.overlay).exists()
    t2 = bm.plan_jobs("2", planners=["config"], seeds=[0])
    assert {j.train.overlay.parent.name for j in t2 if j.method != "adaptformer"} == {"ablations"}
    assert {j.env for j in t2} == set(bm.TABLE2_ROWS)


def test_filters_and_unknown_names():
    jobs = bm.plan_jobs("1", rows=["GoToObjMazeS4G2"], methods=["leap"], planners=["config"])
    assert [(j.env, j.method, j.stochastic) for j in jobs] == [("GoToObjMazeS4G2", "leap", False),
                                                               ("GoToObjMazeS4G2", "leap", True)]
    with pytest.raises(bm.BenchmarkError) as err:
        bm.plan_jobs("1", rows=["GoToMaze"])
    msg = str(err.value)
    assert "\n" not in msg and "GoToMaze" in msg and all(r in msg for r in bm.TABLE1_ROWS)
    with pytest.raises(bm.BenchmarkError) as err:
        bm.plan_jobs("2", methods=["leap"])
    assert "no_entropy" in str(err.value) and "\n" not in str(err.value)


def test_cli_unknown_method_is_one_line(monkeypatch, capsys):
    from adaptformer.cli import main

    monkeypatch.chdir(REPO)
    with pytest.raises(SystemExit) as exc:
        main(["benchmark", "--methods", "bc", "--dry-run"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "leap_no_gc" in err and "'bc'" in err


def test_table1_json_shape_paper_values_and_resume(fake):
    calls, tmp = fake
    args = ("--table", "1", "--rows", "GoToObjMazeS4G2", "GoToObjMazeS4G1", "--methods", "adaptformer", "leap",
            "--episodes", "3", "--starts", "2")
    _run(tmp, *args)
    assert sorted(calls["train"]) == [("maze", "adaptformer", None), ("maze", "leap", None)]  # shared by 2 rows
    assert len(calls["eval"]) == 6  # 2 rows x 2 methods + the stochastic G2 row x 2 methods
    payload = json.loads((tmp / "out" / "table1.json").read_text())
    rows = payload["rows"]
    assert len(rows) == 6
    for r in rows:
        assert ENTRY_KEYS <= set(r)
        assert isinstance(r["stochastic"], bool) and r["episodes"] == 250 and r["train_seconds"] == 12.5
        assert r["command"].startswith("adaptformer benchmark --table 1 --rows " + r["env"])
        assert "--episodes 3 --starts 2" in r["command"]
        assert r["protocol"]["maps"] == 3 and r["protocol"]["starts"] == 2
    by = {(r["env"], r["method"], r["stochastic"]): r for r in rows}
    assert by[("GoToObjMazeS4G2", "adaptformer", False)]["paper"] == 0.53
    assert by[("GoToObjMazeS4G2", "leap", True)]["paper"] == 0.26
    assert by[("GoToObjMazeS4G2", "leap", True)]["success_mean"] == 0.25
    assert by[("GoToObjMazeS4G1", "leap", False)]["paper"] == 0.58
    md = (tmp / "out" / "table1.md").read_text()
    assert "| Ours | LEAP |" in md.replace("env | setting ", "")
    assert "50 ± 10 % (paper 53 ± 16 %)" in md and "25 ± 10 % (paper 26 ± 20 %)" in md
    assert "adaptformer benchmark --table 1 --rows GoToObjMazeS4G2 GoToObjMazeS4G1" in md
    # each training counted once, though three rows use it
    assert "Totals: 2 trainings, 0 h 00 min of training; 6 evaluations," in md

    # a rerun skips every finished row and every finished training
    calls["train"].clear(), calls["eval"].clear(), calls["presets"].clear()
    _run(tmp, *args)
    assert calls == {"train": [], "eval": [], "presets": []}
    # an interrupted run resumes: only the missing row is evaluated, its checkpoint reused
    (tmp / "work" / "rows" / "1" / "GoToObjMazeS4G1__leap__det.json").unlink()
    (tmp / "out" / "table1.json").unlink()  # (a row written there would serve as cached)
    _run(tmp, *args)
    assert calls["train"] == [] and calls["eval"] == [("GoToObjMazeS4G1", "maze__leap", 0.0)]
    # other settings are not served from the cache; --force redoes everything
    calls["eval"].clear()
    _run(tmp, *args[:-1], "1")
    assert len(calls["eval"]) == 6 and calls["train"] == []
    calls["eval"].clear()
    _run(tmp, *args, "--force")
    assert len(calls["train"]) == 2 and len(calls["eval"]) == 6


def test_rerunning_some_rows_keeps_the_written_ones(fake):
    """With an empty work dir (a fresh checkout with committed results), running one row rewrites
    that row and keeps every other row already in the output table."""
    import shutil

    calls, tmp = fake
    _run(tmp, "--table", "1", "--rows", "GoToObjMazeS4G2", "--methods", "adaptformer", "leap", "--episodes", "3")
    before = json.loads((tmp / "out" / "table1.json").read_text())["rows"]
    assert len(before) == 4
    shutil.rmtree(tmp / "work")
    calls["eval"].clear()
    _run(tmp, "--table", "1", "--rows", "GoToObjMazeS4G2", "--methods", "adaptformer", "--episodes", "2")
    assert len(calls["eval"]) == 2
    after = {(r["env"], r["method"], r["stochastic"]): r
             for r in json.loads((tmp / "out" / "table1.json").read_text())["rows"]}
    assert len(after) == 4
    assert "--episodes 2" in after[("GoToObjMazeS4G2", "adaptformer", False)]["command"]
    assert "--episodes 3" in after[("GoToObjMazeS4G2", "leap", True)]["command"]
    assert "--episodes 3" in (tmp / "out" / "table1.md").read_text()  # the kept LEAP rows' commands


def test_a_table_written_for_one_setting_lists_only_cached_rows_of_that_setting(fake):
    """Rows cached under --work from a run with other settings (here no --override) stay out of the
    table of a run with an --override and its own --out; rows of the same settings from an earlier
    invocation with other --rows join it."""
    calls, tmp = fake
    base = ("--table", "1", "--methods", "leap", "--episodes", "3")
    bm.benchmark_main([*base, "--rows", "GoToObjMazeS4G1", "--planners", "config", "--work", str(tmp / "work"),
                       "--out", str(tmp / "plain"), "--no-progress"])
    over = (*base, "--planners", "config", "--override", "model.lr=0.001", "--work", str(tmp / "work"), "--no-progress")
    bm.benchmark_main([*over, "--rows", "GoToLocalS8N7G2", "--out", str(tmp / "lr")])
    rows = json.loads((tmp / "lr" / "table1.json").read_text())["rows"]
    assert {(r["env"], *r["settings"]["overrides"]) for r in rows} == {("GoToLocalS8N7G2", "model.lr=0.001")}
    bm.benchmark_main([*over, "--rows", "GoToSeqS5R2", "--out", str(tmp / "lr2")])
    rows = json.loads((tmp / "lr2" / "table1.json").read_text())["rows"]
    assert {r["env"] for r in rows} == {"GoToLocalS8N7G2", "GoToSeqS5R2"}  # same settings: joined
    assert all(r["settings"]["overrides"] == ["model.lr=0.001"] for r in rows)
    # a cached row trained from other configs' text (an edited config or profile) does not join either
    cached = tmp / "work" / "rows" / "1" / "GoToLocalS8N7G2__leap__det.json"
    cached.write_text(json.dumps({**json.loads(cached.read_text()), "configs": "0123abcd"}))
    bm.benchmark_main([*over, "--rows", "GoToSeqS5R2", "--out", str(tmp / "lr3")])
    rows = json.loads((tmp / "lr3" / "table1.json").read_text())["rows"]
    assert {(r["env"], r["stochastic"]) for r in rows} == {("GoToSeqS5R2", False), ("GoToLocalS8N7G2", True)}


def test_rows_cached_but_not_asked_for_never_overwrite_the_written_ones(fake, capsys):
    """A work folder holding rows that differ from the --out table (e.g. a seed half retrained there
    for another --out) adds rows of the same settings the table lacks but replaces none of its rows
    unless this run asks for them: one note names the rows kept; naming them writes them. A row
    cached there with other settings (--episodes 3) is neither added nor noted."""
    calls, tmp = fake
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap", "adaptformer")
    written = {r["method"]: r for r in json.loads((tmp / "out" / "table1.json").read_text())["rows"]}
    other = ["--work", str(tmp / "work"), "--out", str(tmp / "other"), "--no-progress", "--planners", "config"]
    bm.benchmark_main(["--rows", "GoToObjMazeS4G2", "--methods", "leap", *other])
    bm.benchmark_main(["--rows", "GoToObjMazeS4G2", "--methods", "adaptformer", "--episodes", "3", *other])
    cached = tmp / "work" / "rows" / "1" / "GoToObjMazeS4G1__leap__det.json"  # as if re-evaluated there since
    cached.write_text(json.dumps({**json.loads(cached.read_text()), "success_mean": 0.7}))
    capsys.readouterr()
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "adaptformer")  # cached: nothing runs
    out = capsys.readouterr().out
    note = [line for line in out.splitlines() if line.startswith("note:")]
    assert len(note) == 1 and "1 row(s) cached in" in note[0] and "GoToObjMazeS4G1 leap (config planner, seed 0)" in note[0]
    rows = json.loads((tmp / "out" / "table1.json").read_text())["rows"]
    by = {(r["env"], r["method"], r["stochastic"]): r for r in rows}
    assert by[("GoToObjMazeS4G1", "leap", False)] == written["leap"]  # the written row, not the cached one
    assert ("GoToObjMazeS4G2", "leap", False) in by  # a row of the same settings the table lacked: added
    assert ("GoToObjMazeS4G2", "adaptformer", False) not in by  # other settings: not this table's
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap")  # asked for: written
    assert "note:" not in capsys.readouterr().out
    rows = json.loads((tmp / "out" / "table1.json").read_text())["rows"]
    leap = [r for r in rows if (r["env"], r["method"], r["stochastic"]) == ("GoToObjMazeS4G1", "leap", False)]
    assert len(leap) == 1 and leap[0]["success_mean"] == 0.7


def test_an_unreadable_output_table_is_refused_before_any_run(fake, capsys):
    """A damaged results/table1.json (a bad merge, a truncated copy) is neither ignored nor overwritten:
    the benchmark stops before training, with one line naming the file and the fixes."""
    from adaptformer.cli import main

    calls, tmp = fake
    (tmp / "out").mkdir()
    for text in ('{"rows": [{"env": "GoToObjMazeS4G2", ', '["not", "a", "table"]'):
        (tmp / "out" / "table1.json").write_text(text)
        with pytest.raises(SystemExit) as e:
            main(["benchmark", "--table", "1", "--rows", "GoToObjMazeS4G2", "--methods", "leap", "--episodes", "2",
                  "--work", str(tmp / "work"), "--out", str(tmp / "out"), "--no-progress"])
        err = capsys.readouterr().err.strip()
        assert e.value.code == 2 and err.count("\n") == 0, err
        assert "table1.json is not a readable table" in err and "--out" in err and "git checkout" in err
        assert (tmp / "out" / "table1.json").read_text() == text
        assert calls == {"train": [], "eval": [], "presets": []} and not (tmp / "out" / "table1.md").exists()


def test_table2_and_demos_outputs(fake):
    calls, tmp = fake
    _run(tmp, "--table", "2", "--rows", "GoToSeqS5R2", "--episodes", "2", "--seeds", "1", "--train-seeds", "0")
    rows = json.loads((tmp / "out" / "table2.json").read_text())["rows"]
    assert [r["method"] for r in rows] == ["adaptformer", *bm.ABLATIONS]
    assert {r["method"]: r["paper"] for r in rows} == {"adaptformer": 0.45, "no_gc": 0.29, "no_action_rtg": 0.35,
                                                      "no_entropy": 0.38, "no_discriminator": 0.38}
    md = (tmp / "out" / "table2.md").read_text()
    assert "w/o action token + RTG" in md and "(35 ± 3 %)" in md and "(paper 10 ± 2 %)" in md
    assert "| GoToSeqS5R2 | config | w/o GC | 1 | 50.0 (29 ± 2 %) | 0.0 (paper 16 ± 3 %) | 50 |" in md
    summary = json.loads((tmp / "out" / "table2.json").read_text())["summary"]
    assert [(r["method"], r["seeds"], r["success_se"]) for r in summary][:2] == [("adaptformer", [0], None),
                                                                                 ("no_gc", [0], None)]

    _run(tmp, "--table", "demos", "--demos", "10", "20", "--episodes", "2", "--starts", "1")
    assert sorted(calls["train"][-4:]) == [("maze", "adaptformer", 10), ("maze", "adaptformer", 20),
                                           ("maze", "leap", 10), ("maze", "leap", 20)]
    data = json.loads((tmp / "out" / "demos_vs_success.json").read_text())["rows"]
    assert sorted((r["demos"], r["method"]) for r in data) == [(10, "adaptformer"), (10, "leap"),
                                                               (20, "adaptformer"), (20, "leap")]
    assert all(r["paper"] is None for r in data)  # the figure has no published points
    png = tmp / "out" / "demos_vs_success.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_table2_variants_run_on_request_beside_the_full_model(fake):
    """The variants of configs/variants/ are Table 2 methods that only run when --methods names them;
    each trains its own overlay and is compared with the full model over the seeds both have."""
    calls, tmp = fake
    assert not set(bm.VARIANTS) & {j.method for j in bm.plan_jobs("2", planners=["paper"], seeds=[0])}
    for v in bm.VARIANTS:
        spec = bm.TrainSpec("maze", v)
        assert spec.overlay == bm.CONFIG_DIR / "variants" / f"{v}.yaml" and (REPO / spec.overlay).exists()
        assert spec.digest() != bm.TrainSpec("maze", "adaptformer").digest()
    _run(tmp, "--table", "2", "--rows", "GoToSeqS5R2", "--methods", "adaptformer", *bm.VARIANTS,
         "--episodes", "2", "--seeds", "1", "--train-seeds", "0", "1")
    assert sorted(m for _, m, _ in calls["train"]) == sorted(["adaptformer", *bm.VARIANTS] * 2)
    body = json.loads((tmp / "out" / "table2.json").read_text())
    assert {r["method"]: r["paper"] for r in body["rows"]} == {"adaptformer": 0.45, "entropy_policy": None,
                                                              "disc_plan": None}
    summary = {r["method"]: r for r in body["summary"]}
    assert summary["entropy_policy"]["drop_seeds"] == [0, 1] and summary["entropy_policy"]["drop_mean"] == 0.0
    md = (tmp / "out" / "table2.md").read_text()
    assert "| GoToSeqS5R2 | config | full, entropy of π (measure: policy) | 2 | 50.0 ± 0.0 (-) | 0.0 ± 0.0 (paper -) |" in md
    assert "full, plan fakes (fakes: plan)" in md and "configs/variants/" in md


def test_variant_overlays_change_one_plugin_setting_of_the_full_model():
    """Each variant is configs/methods/adaptformer.yaml with one plug-in setting changed, so its row
    differs from the full model's by that setting alone."""
    import yaml

    full = yaml.safe_load((REPO / "configs" / "methods" / "adaptformer.yaml").read_text())["model"]
    changed = {"entropy_policy": ("entropy", {"measure": "policy"}), "disc_plan": ("discriminator", {"fakes": "plan"})}
    assert set(changed) == set(bm.VARIANTS)
    for v, (plugin, setting) in changed.items():
        model = yaml.safe_load((REPO / "configs" / "variants" / f"{v}.yaml").read_text())["model"]
        want = {**full, "plugins": {**full["plugins"], plugin: {**full["plugins"][plugin], **setting}}}
        assert model == want, v


def test_overlay_caps_validation_and_fixes_dirs(tmp_path, monkeypatch):
    monkeypatch.chdir(REPO)
    spec = bm.TrainSpec("maze", "leap")
    ov = bm.make_overlay(spec, tmp_path / "run", epochs=2, val_maps=3)
    cbs = {c["class_path"].rsplit(".", 1)[-1]: c["init_args"] for c in ov["trainer"]["callbacks"]}
    assert cbs["PlannerCallback"]["n_maps"] == 3
    ckpts = [c["init_args"] for c in ov["trainer"]["callbacks"] if c["class_path"].endswith("ModelCheckpoint")]
    best = next(c for c in ckpts if c.get("monitor") == "val/success")
    assert cbs["PlannerCallback"]["every_n_epochs"] == 2 and best["every_n_epochs"] == 2
    assert len(ckpts) == 2 and all(c["dirpath"] == str(tmp_path / "run" / "checkpoints") for c in ckpts)
    assert ov["trainer"]["logger"]["init_args"]["save_dir"] == str(tmp_path / "run")
    import yaml

    row = yaml.safe_load((REPO / "configs" / "maze.yaml").read_text())
    row_every = row["trainer"]["callbacks"][0]["init_args"]["every_n_epochs"]
    # without an epoch cap the row config's own validation interval stands
    assert bm.make_overlay(spec, tmp_path, epochs=None)["trainer"]["callbacks"][0]["init_args"]["every_n_epochs"] == row_every
    # training settings change the run folder, so differently trained checkpoints never mix
    assert bm.run_dir(tmp_path, spec, bm.Settings()) != bm.run_dir(tmp_path, spec, bm.Settings(epochs=1))


def test_multiroom_validation_rollouts_use_each_methods_test_planner():
    """MultiRoom's PlannerCallback has no planner overrides: it rolls out with the model's planner,
    the row config's for Adaptformer and the overlay's own for LEAP (which replaces the whole dict)."""
    proc = subprocess.run([sys.executable, "-m", "adaptformer.cli", "fit", "--config", "configs/multiroom.yaml",
                           "--config", "configs/methods/leap.yaml", "--print_config"],
                          capture_output=True, text=True, timeout=120, cwd=REPO)
    assert proc.returncode == 0, proc.stderr[-2000:]
    import yaml

    printed = yaml.safe_load(proc.stdout)
    row = yaml.safe_load((REPO / "configs" / "multiroom.yaml").read_text())
    rollouts = next(c for c in row["trainer"]["callbacks"] if c["class_path"].endswith("PlannerCallback"))
    assert "planner" not in rollouts["init_args"]
    assert row["model"]["planner"]["n_samples"] == 16 and "warm_start" in row["model"]["planner"]["plugins"]
    assert printed["model"]["planner"] == {"iterations": 10, "n_samples": 1, "argmax": True, "execute": "horizon"}


def test_overlay_caps_the_first_rollout_epoch_on_the_schedule(tmp_path, monkeypatch):
    """A row config rolling out at epochs 20, 25, 30 (start_epoch 20, every 5): a shorter budget still
    gets one round, at its last epoch on the every_n schedule, so it still picks a checkpoint."""
    import yaml

    (tmp_path / "rollouts.yaml").write_text(yaml.safe_dump({"trainer": {"max_epochs": 30, "callbacks": [
        {"class_path": "adaptformer.training.planner_callback.PlannerCallback",
         "init_args": {"env_ids": ["MultiRoomN2S4"], "every_n_epochs": 5, "start_epoch": 20}},
        {"class_path": "lightning.pytorch.callbacks.ModelCheckpoint",
         "init_args": {"monitor": "val/success", "mode": "max", "every_n_epochs": 5}}]}}))
    monkeypatch.setattr(bm.jobs, "CONFIG_DIR", tmp_path)
    spec = bm.TrainSpec("rollouts", "adaptformer")

    from adaptformer.training.planner_callback import PlannerCallback

    def rollout_epochs(epochs):
        rollouts, best = (c["init_args"] for c in bm.make_overlay(spec, tmp_path, epochs=epochs)["trainer"]["callbacks"])
        assert best["every_n_epochs"] == rollouts["every_n_epochs"]  # the checkpoint saves on the epochs that log val/success
        due = PlannerCallback(**rollouts).due
        return [e + 1 for e in range(epochs or 30) if due(e)]

    assert rollout_epochs(None) == rollout_epochs(30) == [20, 25, 30]
    assert rollout_epochs(22) == [20]
    assert rollout_epochs(12) == [10]
    assert rollout_epochs(7) == [5]
    assert rollout_epochs(3) == [3]


def test_select_checkpoint_prefers_best(tmp_path):
    ck = tmp_path / "checkpoints"
    ck.mkdir()
    with pytest.raises(bm.BenchmarkError):
        bm.select_checkpoint(tmp_path)
    (ck / "last.ckpt").write_text("x")
    assert bm.select_checkpoint(tmp_path) == (ck / "last.ckpt", "last")
    (ck / "best-epoch=4.ckpt").write_text("x")
    assert bm.select_checkpoint(tmp_path) == (ck / "best-epoch=4.ckpt", "best val/success")


def test_paper_numbers():
    assert paper.TABLE1["MultiRoomN2S4"]["deterministic"]["adaptformer"]["mean"] == 0.71
    assert paper.paper_value("GoToLocalS8N7G2", "leap_no_gc", stochastic=True) == {"mean": 0.97, "std": 0.01}
    assert paper.paper_value("GoToObjMazeS4G2", "no_gc") == {"mean": 0.32, "std": 0.19}
    assert paper.paper_value("KeyCorridorS3R3", "leap") == {"mean": 0.21, "std": 0.03}
    assert paper.paper_value("GoToSeqS5R2", "leap", stochastic=True) is None


def _tiny(tmp_path, epochs=1, batches=2) -> list[str]:
    """CLI options of a seconds-long benchmark: tiny model and data, one map, work and out under tmp_path
    (batches=None: whole epochs)."""
    limit = ["--override", f"trainer.limit_train_batches={batches}"] if batches else []
    return ["--planners", "config", "--epochs", str(epochs), "--episodes", "2", "--starts", "1", "--val-maps", "1", "--no-progress",
            "--override", "model.d_model=32", "--override", "model.n_layers=1", "--override", "model.n_heads=2",
            "--override", "data.episodes=12", *limit, "--work", str(tmp_path / "work"), "--out", str(tmp_path / "out")]


@pytest.mark.slow
def test_end_to_end_tiny_benchmark(tmp_path):
    """The real CLI: fit (subprocess) + evaluation of one row, files written, a rerun served from cache."""
    env = {**os.environ, "ADAPTFORMER_DATA": str(tmp_path / "data")}
    cmd = [sys.executable, "-m", "adaptformer.cli", "benchmark", "--table", "1", "--rows", "GoToObjMazeS4G1",
           "--methods", "leap", *_tiny(tmp_path)]
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    rows = json.loads((tmp_path / "out" / "table1.json").read_text())["rows"]
    assert [(r["env"], r["method"], r["episodes"]) for r in rows] == [("GoToObjMazeS4G1", "leap", 2)]
    assert 0.0 <= rows[0]["success_mean"] <= 1.0 and rows[0]["train_seconds"] > 0
    assert Path(rows[0]["checkpoint"]).exists()
    again = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and "cached GoToObjMazeS4G1__leap__det" in again.stdout


def test_tables_hold_rows_of_earlier_invocations(fake):
    """Rows run by separate invocations (other --rows, other settings) all land in table1.json, in table order,
    each with its own command; the markdown lists every command."""
    calls, tmp = fake
    _run(tmp, "--rows", "MultiRoomN2S4", "--methods", "adaptformer")
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap", "adaptformer", "--episodes", "3")
    payload = json.loads((tmp / "out" / "table1.json").read_text())
    got = [(r["env"], r["method"]) for r in payload["rows"]]
    assert got == [("GoToObjMazeS4G1", "adaptformer"), ("GoToObjMazeS4G1", "leap"), ("MultiRoomN2S4", "adaptformer")]
    md = (tmp / "out" / "table1.md").read_text()
    assert "--rows MultiRoomN2S4 --methods adaptformer --planners config --train-seeds 0 --work" in md
    assert "--rows GoToObjMazeS4G1 --methods leap --planners config --train-seeds 0 --episodes 3 --work" in md
    assert "train 12 s" in md


def test_a_differently_trained_run_names_the_written_rows_it_replaces(fake, capsys):
    """A run whose rows would replace rows of the --out table trained with other overrides says so before
    any work (one note naming each such row and how to keep both); a rerun with the same training, other
    rows and another --out say nothing."""
    calls, tmp = fake
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap", "adaptformer")
    assert "note:" not in capsys.readouterr().out
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap", "--episodes", "3")  # eval settings only
    assert "note:" not in capsys.readouterr().out
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap", "--override", "model.d_model=32")
    out = capsys.readouterr().out
    note = [line for line in out.splitlines() if line.startswith("note:")]
    assert len(note) == 1 and out.index(note[0]) < out.index("[benchmark 1/1]")  # before the work
    assert "1 row(s) of " in note[0] and "table1.json" in note[0] and "own --out" in note[0]
    assert "GoToObjMazeS4G1 leap (config planner, seed 0; trained with overrides none (this run: model.d_model=32))" in note[0]
    assert "adaptformer" not in note[0]  # not in this run
    rows = json.loads((tmp / "out" / "table1.json").read_text())["rows"]
    leap = [r for r in rows if r["method"] == "leap"]
    assert len(leap) == 1 and leap[0]["settings"]["overrides"] == ["model.d_model=32"]  # what the note said
    bm.benchmark_main(["--rows", "GoToObjMazeS4G1", "--methods", "leap", "--planners", "config", "--override",
                       "model.d_model=16", "--work", str(tmp / "work"), "--out", str(tmp / "other"), "--no-progress"])
    assert "note:" not in capsys.readouterr().out  # its own --out: nothing replaced
    # settings that reach the fit as they were are no difference: the overlay's own sub-goal dropout
    # and the config's epoch count (maze.yaml: 30)
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "adaptformer", "--override", "model.subgoal_dropout=0.5",
         "--epochs", "30")
    out = capsys.readouterr().out
    assert "replace them there" not in out
    # the leap row cached for the other --out (d_model=16, other settings than this run's) neither
    # overwrites the written one (d_model=32) nor is noted
    assert "were not asked for by this run" not in out
    rows = json.loads((tmp / "out" / "table1.json").read_text())["rows"]
    assert [r["settings"]["overrides"] for r in rows if r["method"] == "leap"] == [["model.d_model=32"]]
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "adaptformer", "--override", "model.subgoal_dropout=0.0")
    note = [line for line in capsys.readouterr().out.splitlines() if line.startswith("note:") and "replace" in line]
    assert len(note) == 1 and "adaptformer (config planner, seed 0; trained with overrides model.subgoal_dropout=0.5 " \
        "(this run: model.subgoal_dropout=0.0))" in note[0] and "epochs" not in note[0]


def test_each_planner_preset_is_its_own_row_from_one_training(fake):
    """--planners paper extended: every (row, method) is evaluated once per preset from one training,
    each row records its planner and preset text, caches under its own key and reruns with its own
    command; the table shows one line per planner."""
    calls, tmp = fake
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap", "adaptformer", "--planners", "paper", "extended")
    assert len(calls["train"]) == 2 and len(calls["eval"]) == 4
    paper_yaml = bm.planner_preset("paper")
    assert paper_yaml == {"energy": "window", "accept": "always", "plugins": {}}
    assert calls["presets"].count(paper_yaml) == 2 and calls["presets"].count(bm.planner_preset("extended")) == 2
    rows = json.loads((tmp / "out" / "table1.json").read_text())["rows"]
    assert [(r["method"], r["planner"]) for r in rows] == [
        ("adaptformer", "paper"), ("leap", "paper"), ("adaptformer", "extended"), ("leap", "extended")]
    assert rows[0]["settings"]["planner_preset"] == {"paper": paper_yaml}
    assert "--methods adaptformer --planners paper --train-seeds 0 --work" in rows[0]["command"]
    assert (tmp / "work" / "rows" / "1" / "GoToObjMazeS4G1__leap__det__planner-extended.json").exists()
    md = (tmp / "out" / "table1.md").read_text()
    assert "| GoToObjMazeS4G1 | deterministic | paper |" in md and "| GoToObjMazeS4G1 | deterministic | extended |" in md
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap", "adaptformer", "--planners", "extended")
    assert len(calls["eval"]) == 4  # cached
    with pytest.raises(bm.BenchmarkError, match="unknown planner preset 'fast'; valid presets: config, extended"):
        _run(tmp, "--rows", "GoToObjMazeS4G1", "--planners", "fast")


def test_a_row_of_the_checkpoint_s_own_planner_is_stale_when_planner_defaults_change(fake, monkeypatch):
    """The config planner fills the checkpoint's settings in with PlannerConfig's defaults: a row records
    those that differ from the ones rows were cached under before (none today: the keys are as before),
    and a row cached under other defaults is evaluated again (the training is reused); a preset's rows
    record the preset alone."""
    import dataclasses

    from adaptformer.evaluation.benchmark import jobs
    from adaptformer.planner.config import PlannerConfig

    assert set(jobs.CACHED_PLANNER_DEFAULTS) <= {f.name for f in dataclasses.fields(PlannerConfig)}
    calls, tmp = fake
    monkeypatch.setattr(jobs, "CACHED_PLANNER_DEFAULTS", dataclasses.asdict(PlannerConfig()))
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap")
    row = json.loads((tmp / "out" / "table1.json").read_text())["rows"][0]
    assert "planner_defaults" not in row["settings"]
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap")
    assert (len(calls["train"]), len(calls["eval"])) == (1, 1)  # cached
    now = PlannerConfig().energy  # the rows above as if cached under another default energy
    monkeypatch.setattr(jobs, "CACHED_PLANNER_DEFAULTS", {**dataclasses.asdict(PlannerConfig()),
                                                          "energy": "window" if now != "window" else "per_step"})
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap")
    assert (len(calls["train"]), len(calls["eval"])) == (1, 2)
    row = json.loads((tmp / "out" / "table1.json").read_text())["rows"][0]
    assert row["settings"]["planner_defaults"] == {"energy": now}
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap", "--planners", "paper")
    paper = [r for r in json.loads((tmp / "out" / "table1.json").read_text())["rows"] if r["planner"] == "paper"]
    assert "planner_defaults" not in paper[0]["settings"]


def test_planner_settings_are_part_of_the_row_cache(fake):
    calls, tmp = fake
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap")
    assert len(calls["eval"]) == 1 and len(calls["train"]) == 1
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap", "--planner", "plugins.warm_start={}")
    assert len(calls["eval"]) == 2 and len(calls["train"]) == 1  # re-evaluated, training reused
    rows = json.loads((tmp / "out" / "table1.json").read_text())["rows"]
    assert rows[0]["settings"]["planner"] == ["plugins.warm_start={}"]
    assert "--planner 'plugins.warm_start={}'" in rows[0]["command"]
    with pytest.raises(ValueError, match="unknown planner key"):
        _run(tmp, "--rows", "GoToObjMazeS4G1", "--planner", "bogus=1")
    with pytest.raises(ValueError, match="accept must be one of"):  # a bad value too fails before any work
        _run(tmp, "--rows", "GoToObjMazeS4G2", "--planner", "accept=far")
    with pytest.raises(ValueError, match="unknown planner key 'warm_start'"):  # a plug-in is no key: one line
        _run(tmp, "--rows", "GoToObjMazeS4G2", "--planner", "warm_start=true")
    assert len(calls["eval"]) == 2 and len(calls["train"]) == 1


def test_a_row_evaluated_with_other_settings_is_set_aside_and_comes_back(fake):
    """Evaluating a cached row with other planner settings keeps the earlier row and its episodes
    (rows/.../<key>@<tag>.json, eval/.../<key>@<tag>/) instead of overwriting them; asking for the
    earlier settings again swaps it back without evaluating, and only the current one is tabled."""
    calls, tmp = fake
    work, key = tmp / "work", "GoToObjMazeS4G1__leap__det"
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap")
    first = json.loads((work / "rows" / "1" / f"{key}.json").read_text())
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap", "--planner", "plugins.warm_start={}")
    assert len(calls["eval"]) == 2
    aside = work / "rows" / "1" / f"{key}@{bm.settings_tag(first['settings'])}-{first['configs']}.json"
    assert json.loads(aside.read_text()) == first
    eval_aside = work / "eval" / "1" / aside.stem
    assert json.loads((eval_aside / "results.json").read_text()) == {"planner": []}
    assert json.loads((work / "eval" / "1" / key / "results.json").read_text()) == {"planner": ["plugins.warm_start={}"]}
    rows = json.loads((tmp / "out" / "table1.json").read_text())["rows"]
    assert len(rows) == 1 and rows[0]["settings"]["planner"] == ["plugins.warm_start={}"]

    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap")  # the first settings again: cached
    assert len(calls["eval"]) == 2
    assert json.loads((work / "rows" / "1" / f"{key}.json").read_text()) == first
    assert json.loads((work / "eval" / "1" / key / "results.json").read_text()) == {"planner": []}
    assert not aside.exists() and not eval_aside.exists()
    rows = json.loads((tmp / "out" / "table1.json").read_text())["rows"]
    assert len(rows) == 1 and "planner" not in rows[0]["settings"]
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap", "--planner", "plugins.warm_start={}")
    assert len(calls["eval"]) == 2  # and the second settings are still there
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap", "--force")  # --force redoes in place
    assert len(calls["eval"]) == 3 and len(list((work / "rows" / "1").glob(f"{key}@*.json"))) == 1


def _dry(tmp, capsys, *args):
    """The --dry-run lines of a run, and the files under work before and after it (it moves nothing)."""
    before = sorted(p.relative_to(tmp) for p in (tmp / "work").rglob("*"))
    capsys.readouterr()
    _run(tmp, *args, "--dry-run")
    lines = capsys.readouterr().out.splitlines()
    assert sorted(p.relative_to(tmp) for p in (tmp / "work").rglob("*")) == before
    return lines


def test_an_edited_config_trains_again_and_keeps_the_old_run_and_rows(fake, monkeypatch, capsys):
    """A training and its rows are tied to the text of the row config and overlay: after an edit the
    run folder is moved to train/<run>@<old digest>/, the row is set aside, both are made again;
    restoring the text brings the earlier row back without evaluating. Runs and rows from before
    digests were kept are reused as they are. --dry-run says which of these a run would do."""
    calls, tmp = fake
    args = ("--rows", "GoToObjMazeS4G1", "--methods", "leap")
    cfg = tmp / "configs"
    shutil.copytree(REPO / "configs", cfg)
    monkeypatch.setattr(bm.jobs, "CONFIG_DIR", cfg)
    work, key = tmp / "work", "GoToObjMazeS4G1__leap__det"
    row, rdir = work / "rows" / "1" / f"{key}.json", work / "train" / "maze__leap"
    train_line, eval_line, total = _dry(tmp, capsys, *args)
    assert train_line.endswith(str(rdir)) and eval_line.endswith(f"{key}.json")
    assert total.startswith("1 trainings (1 to run), 1 evaluations (1 to run)")
    _run(tmp, *args)
    _run(tmp, *args)  # unchanged: all cached
    assert (len(calls["train"]), len(calls["eval"])) == (1, 1)
    train_line, eval_line, total = _dry(tmp, capsys, *args)
    assert train_line.endswith("(not needed: its rows are cached)")
    assert eval_line.endswith(f"{key}.json (cached)") and total.startswith("1 trainings (0 to run), 1 evaluations (0 to run)")
    assert "(--force: trained again)" in _dry(tmp, capsys, *args, "--force")[0]
    # another planner setting: the training is reused, the row evaluated again
    train_line, eval_line, total = _dry(tmp, capsys, *args, "--planner", "plugins.warm_start={}")
    assert train_line.endswith(f"(cached: {rdir / 'checkpoints' / 'last.ckpt'})") and eval_line.endswith(f"{key}.json")
    assert total.startswith("1 trainings (0 to run), 1 evaluations (1 to run)")
    first, old = json.loads(row.read_text()), bm.TrainSpec("maze", "leap").digest()
    assert first["configs"] == old == json.loads((rdir / "configs.json").read_text())["digest"]

    overlay = cfg / "methods" / "leap.yaml"
    text = overlay.read_text()
    overlay.write_text(text.replace("iterations: 10", "iterations: 12"))
    train_line, eval_line, total = _dry(tmp, capsys, *args)
    assert train_line.endswith(f"(configs changed since it was trained: moved to maze__leap@{old}, trained again)")
    assert eval_line.endswith(f"{key}.json") and total.startswith("1 trainings (1 to run), 1 evaluations (1 to run)")
    _run(tmp, *args)
    assert (len(calls["train"]), len(calls["eval"])) == (2, 2)
    assert (work / "train" / f"maze__leap@{old}" / "checkpoints" / "last.ckpt").exists()
    aside = work / "rows" / "1" / f"{key}@{bm.settings_tag(first['settings'])}-{old}.json"
    assert json.loads(aside.read_text()) == first
    assert json.loads(row.read_text())["configs"] == bm.TrainSpec("maze", "leap").digest() != old
    rows = json.loads((tmp / "out" / "table1.json").read_text())["rows"]
    assert len(rows) == 1 and rows[0]["configs"] != old

    overlay.write_text(text)  # the earlier text again: its row comes back, nothing is run
    tag = f"{bm.settings_tag(first['settings'])}-{old}"
    assert _dry(tmp, capsys, *args)[1].endswith(f"(cached as {key}@{tag}.json: brought back)")
    _run(tmp, *args)
    assert (len(calls["train"]), len(calls["eval"])) == (2, 2)
    assert json.loads(row.read_text()) == first

    # a run folder and row from before digests were kept: reused after an edit
    (rdir / "configs.json").unlink(missing_ok=True)
    legacy = {k: v for k, v in first.items() if k != "configs"}
    row.write_text(json.dumps(legacy))
    assert (rdir / "train.json").exists()
    overlay.write_text(text.replace("iterations: 10", "iterations: 14"))
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap")
    assert (len(calls["train"]), len(calls["eval"])) == (2, 2)


def test_demos_equal_to_config_reuse_plain_training(tmp_path):
    plain = bm.TrainSpec("maze", "adaptformer")
    assert bm.config_demos(plain) == 500  # configs/maze.yaml data.episodes
    same = bm.TrainSpec("maze", "adaptformer", 500)
    other = bm.TrainSpec("maze", "adaptformer", 50)
    s = bm.Settings()
    assert bm.run_dir(tmp_path, same, s) == bm.run_dir(tmp_path, plain, s)
    assert bm.run_dir(tmp_path, other, s) == tmp_path / "train" / "maze__adaptformer__demos50"
    # the Figure 3 row of the default count still has its own row key
    assert bm.Job("demos", "GoToObjMazeS4G2", "adaptformer", False, same).key.endswith("__demos500")


@pytest.mark.parametrize("argv", [
    ["--table", "1"],
    ["--table", "1", "--rows", "GoToObjMazeS4G2", "GoToObjMazeS4G1", "--methods", "leap", "adaptformer",
     "--epochs", "3", "--planner", "plugins.warm_start={}", "--override", "model.d_model=32"],
    ["--table", "2", "--rows", "GoToSeqS5R2", "--episodes", "4"],
    ["--table", "demos", "--demos", "50", "1000", "--methods", "leap"],
])
def test_jobs_groups_rerun_exactly_their_jobs(argv):
    """--jobs N runs one `adaptformer benchmark` per training; each child's arguments select exactly the rows
    of its training and keep every setting that changes the training or the evaluation."""
    args = bm.build_parser().parse_args([*argv, "--jobs", "2"])
    jobs = bm.plan_jobs(args.table, args.rows, args.methods, args.demos, args.planners, args.train_seeds)
    groups = bm.training_groups(jobs)
    assert sorted(j.key for _, g in groups for j in g) == sorted(j.key for j in jobs)
    base = bm.Settings(episodes=args.episodes, epochs=args.epochs, overrides=tuple(bm.parse_overrides(args.override)),
                       planner=tuple(args.planner))
    for spec, group in groups:
        child = bm.build_parser().parse_args(bm.group_argv(args, base, spec, group))
        assert child.jobs == 1 and child.no_progress
        assert bm.plan_jobs(child.table, child.rows, child.methods, child.demos, child.planners,
                            child.train_seeds) == group
        s = bm.Settings(episodes=child.episodes, epochs=child.epochs,
                        overrides=tuple(bm.parse_overrides(child.override)), planner=tuple(child.planner))
        assert s.eval_settings() == base.eval_settings() and s.train_tag() == base.train_tag()


def test_training_tags_stay_the_folders_that_trainings_were_saved_under():
    """A training's folder is named by the tag of the settings that change its weights; a tag that
    changed would make every cached training (and the committed tables' commands) train again."""
    value_map = ("model.value_iteration=20", "model.value_iteration_kind=shortest_path",
                 "model.value_supervision=1.0", "model.value_features=relative")
    assert bm.Settings().train_tag() == ""
    assert bm.Settings(episodes=5, seeds=2, planner=("plugins.warm_start={}",)).train_tag() == ""  # evaluation only
    assert bm.Settings(overrides=value_map).train_tag() == "6197e57b"
    assert bm.Settings(overrides=(*value_map, "model.plugins.goal_augmentation.order=next")).train_tag() == "86b9ac5c"
    assert bm.Settings(epochs=10, overrides=("model.subgoal_dropout=0.5",)).train_tag() == "686d2636"
    assert bm.Settings(val_maps=5).train_tag() == "c542e0f5"
    assert len({bm.Settings(epochs=e).train_tag() for e in (1, 2, 3)}) == 3


@pytest.mark.slow
def test_jobs_runs_trainings_side_by_side_and_reports_failures(tmp_path):
    """The real CLI with --jobs 2: two trainings in two processes, both rows in the table, a log per training;
    a training that fails is named in one line with its log, and the finished rows are kept."""
    env = {**os.environ, "ADAPTFORMER_DATA": str(tmp_path / "data")}
    tiny = _tiny(tmp_path)
    cmd = [sys.executable, "-m", "adaptformer.cli", "benchmark", "--table", "1", "--rows", "GoToObjMazeS4G1",
           "--methods", "leap", "leap_no_gc", "--jobs", "2", *tiny]
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=400)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    rows = json.loads((tmp_path / "out" / "table1.json").read_text())["rows"]
    assert [(r["env"], r["method"]) for r in rows] == [("GoToObjMazeS4G1", "leap"), ("GoToObjMazeS4G1", "leap_no_gc")]
    assert "started maze__leap " in proc.stdout and "maze__leap_no_gc finished" in proc.stdout
    for name in ("maze__leap", "maze__leap_no_gc"):
        assert "success" in (tmp_path / "work" / "logs" / f"{name}.log").read_text()
    # a group that fails (bad model option in its fit) next to one served from the cache
    bad = [*cmd[:cmd.index("--methods") + 1], "leap", "adaptformer", "--jobs", "2", *tiny,
           "--override", "model.no_such_option=1"]
    proc = subprocess.run(bad, cwd=REPO, env=env, capture_output=True, text=True, timeout=400)
    assert proc.returncode != 0
    err = proc.stderr.strip().splitlines()
    assert err and "trainings failed" in err[-1] and "maze__adaptformer" in err[-1] and ".log" in err[-1]
    assert json.loads((tmp_path / "out" / "table1.json").read_text())["rows"]  # nothing already saved is lost


@pytest.mark.slow
def test_sigterm_stops_jobs_children_and_their_fits(tmp_path):
    """SIGTERM to `adaptformer benchmark --jobs 2` stops both children and their fit processes (none is left
    running) and ends in one line with exit code 130."""
    import signal
    import time

    env = {**os.environ, "ADAPTFORMER_DATA": str(tmp_path / "data")}
    cmd = [sys.executable, "-m", "adaptformer.cli", "benchmark", "--table", "1", "--rows", "GoToObjMazeS4G1",
           "--methods", "leap", "leap_no_gc", "--jobs", "2", *_tiny(tmp_path, epochs=200, batches=None)]
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    logs = [tmp_path / "work" / "train" / d for d in ("maze__leap", "maze__leap_no_gc")]
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not all(any(d.parent.glob(d.name + "__*/fit.log")) for d in logs):
        time.sleep(0.5)
    time.sleep(5)  # the fits are running
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, out[-1500:] + err[-1500:]
    assert err.strip().splitlines()[-1].startswith("adaptformer: interrupted")
    left = subprocess.run(["pgrep", "-f", str(tmp_path / "work")], capture_output=True, text=True).stdout.split()
    if left:  # do not leave them running after a failure
        subprocess.run(["pkill", "-f", str(tmp_path / "work")])
    assert not left, left


def test_table_defaults_come_from_configs_benchmark_yaml(monkeypatch, tmp_path):
    """With no --planners / --train-seeds a table runs its own (configs/benchmark.yaml): Table 1 both
    planners on one seed, Table 2 both planners on three seeds; a broken file is one line."""
    monkeypatch.chdir(REPO)
    t1 = bm.plan_jobs("1", rows=["GoToObjMazeS4G1"], methods=["leap"])
    assert [(j.planner, j.train.seed) for j in t1] == [("paper", None), ("extended", None)]
    t2 = bm.plan_jobs("2", rows=["GoToSeqS5R2"], methods=["no_entropy"])
    assert [(j.planner, j.train.seed) for j in t2] == [(p, s) for p in ("paper", "extended") for s in (None, 1, 2)]
    assert len({j.train for j in t2}) == 3 and t2[1].key.endswith("__seed1__planner-paper")
    cfg = tmp_path / "configs"
    shutil.copytree(REPO / "configs", cfg)
    monkeypatch.setattr(bm.jobs, "CONFIG_DIR", cfg)
    (cfg / "benchmark.yaml").write_text("tables: {'1': {train_seeds: [a]}}\n")
    with pytest.raises(bm.BenchmarkError) as err:
        bm.plan_jobs("1")
    assert "\n" not in str(err.value) and "benchmark.yaml" in str(err.value) and "integers" in str(err.value)


def test_training_seeds_are_their_own_trainings_and_rows(fake, tmp_path):
    """--train-seeds 0 1: seed 0 is the row config's plain training, seed 1 its own run folder, fit
    option and row; the entries say which seed they come from."""
    calls, tmp = fake
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap", "--train-seeds", "0", "1")
    assert sorted(calls["train"]) == [("maze", "leap", None)] * 2
    rows = json.loads((tmp / "out" / "table1.json").read_text())["rows"]
    assert [r["train_seed"] for r in rows] == [0, 1]
    assert rows[1]["checkpoint"].startswith(str(tmp / "work" / "train" / "maze__leap__seed1"))
    assert rows[1]["command"].endswith("--train-seeds 1 --work " + str(tmp / "work") + " --out " + str(tmp / "out"))
    spec = bm.TrainSpec("maze", "leap", seed=1)
    assert bm.run_dir(tmp_path, spec, bm.Settings()).name == "maze__leap__seed1"


def test_table1_markdown_aggregates_training_seeds():
    """A cell with several training seeds shows their mean ± standard error and each seed's success,
    not the last seed's row; one seed keeps the single-run cell; SPL is the mean over seeds."""
    def e(method, seed, success, spl, planner="paper"):
        return {"env": "GoToObjMazeS4G2", "method": method, "stochastic": False, "planner": planner,
                "train_seed": seed, "success_mean": success, "success_std": 0.2, "episodes": 150,
                "spl": spl, "command": "cmd"}

    rows = [e("adaptformer", 0, 0.6, 0.3), e("adaptformer", 1, 0.8, 0.5), e("adaptformer", 2, 0.7, 0.4),
            e("leap", 0, 0.5, 0.2)]
    md = bm.tables.table1_markdown(rows, "cmd")
    line = next(ln for ln in md.splitlines() if ln.startswith("| GoToObjMazeS4G2 |"))
    assert f"70.0 ± {100 * 0.1 / 3 ** 0.5:.1f} % over seeds 0, 1, 2 (60.0, 80.0, 70.0) (paper 53 ± 16 %)" in line
    assert "| 50 ± 20 % (paper" in line  # LEAP: one seed, the single-run cell
    assert "| 0.40/0.20 |" in line
    assert len([ln for ln in md.splitlines() if ln.startswith("| GoToObjMazeS4G2 |")]) == 1
    # seeds run with different settings are listed, not averaged
    rows[1]["settings"] = {"overrides": ["model.lr=0.001"]}
    line = next(ln for ln in bm.tables.table1_markdown(rows, "cmd").splitlines() if ln.startswith("| GoToObjMazeS4G2 |"))
    assert "seeds 0, 1, 2 run with different settings: 60.0, 80.0, 70.0 % (paper 53 ± 16 %)" in line
    # seeds trained from other configs' text (e.g. a seed written before a profile edit) are listed too
    del rows[1]["settings"]
    for r, d in zip(rows[:3], ("aaaa1111", "bbbb2222", "bbbb2222")):
        r["configs"] = d
    line = next(ln for ln in bm.tables.table1_markdown(rows, "cmd").splitlines() if ln.startswith("| GoToObjMazeS4G2 |"))
    assert ("seeds 0, 1, 2 trained from different configs (aaaa1111, bbbb2222, bbbb2222): 60.0, 80.0, 70.0 %"
            in line)
    rows[0]["configs"] = "bbbb2222"  # one digest: the mean again
    line = next(ln for ln in bm.tables.table1_markdown(rows, "cmd").splitlines() if ln.startswith("| GoToObjMazeS4G2 |"))
    assert "% over seeds 0, 1, 2 (60.0, 80.0, 70.0)" in line


@pytest.fixture
def fake_fit(monkeypatch, tmp_path) -> dict:
    """The fit subprocess of bm.train replaced by one that records its command (``seen["cmd"]``) and
    writes a last.ckpt under tmp_path/run; run from the repository."""
    monkeypatch.chdir(REPO)
    seen = {}

    class Proc:
        stdout = __import__("io").BytesIO(b"")

        def __init__(self, cmd, **kw):
            seen["cmd"] = cmd
            ck = tmp_path / "run" / "checkpoints"
            ck.mkdir(parents=True, exist_ok=True)
            (ck / "last.ckpt").write_text("x")

        def wait(self):
            return 0

    monkeypatch.setattr(bm.training.subprocess, "Popen", Proc)
    return seen


def test_fit_gets_the_training_seed(fake_fit, tmp_path):
    """The fit subprocess of a seeded training is given --seed_everything (the command is recorded)."""
    seen = fake_fit
    info = bm.train(bm.TrainSpec("maze", "leap", seed=2), tmp_path / "run", bm.Settings(), progress=False)
    i = seen["cmd"].index("--seed_everything")
    assert seen["cmd"][i + 1] == "2" and "--seed_everything 2" in info["fit_command"]
    assert info["code"] == bm.training.code_version() == json.loads((tmp_path / "run" / "train.json").read_text())["code"]


def test_rows_record_the_code_that_trained_and_evaluated_them(fake):
    """Each row names the commit its training and its evaluation ran (a row can be traced to the code
    that made it once the model code moves on); a training from before that was recorded gives None."""
    import adaptformer

    calls, tmp = fake
    code = bm.training.code_version()
    top = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--show-toplevel"], capture_output=True, text=True)
    imported_here = Path(adaptformer.__file__).resolve().parent.parent == REPO
    if top.returncode == 0 and Path(top.stdout.strip()).resolve() == REPO and imported_here:
        head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short=8", "HEAD"], capture_output=True,
                              text=True).stdout.strip()
        assert code.removesuffix("+dirty") == head
    else:  # an installed copy, or a checkout without git: the package version
        assert code == f"adaptformer {adaptformer.__version__}"
    _run(tmp, "--rows", "GoToObjMazeS4G1", "--methods", "leap")
    row = json.loads((tmp / "out" / "table1.json").read_text())["rows"][0]
    assert row["eval_code"] == code and row["train_code"] is None  # the fake training records none
    assert f"evaluated at {code})" in (tmp / "out" / "table1.md").read_text()


def test_jobs_start_the_longest_training_first_and_dry_run_estimates_the_wall_time(fake, capsys):
    """--jobs N starts the trainings in order of configs/benchmark.yaml's minutes, longest first, and
    --dry-run prints the expected wall time of that packing."""
    calls, tmp = fake
    jobs = bm.plan_jobs("1", rows=["GoToLocalS8N7G2", "GoToObjMazeS4G1"], methods=["leap", "adaptformer"],
                        planners=["config"], seeds=[0])
    minutes = bm.table_defaults("1")["minutes"]
    order = [s.config + "/" + s.method for s, _ in bm.scheduler.longest_first(bm.training_groups(jobs), minutes)]
    assert order == ["maze/adaptformer", "maze/leap", "local/adaptformer", "local/leap"]
    assert bm.packed_wall_minutes([5, 4, 3, 3], 2) == 8 and bm.packed_wall_minutes([5, 4, 3, 3], 1) == 15
    capsys.readouterr()
    _run(tmp, "--rows", "GoToLocalS8N7G2", "GoToObjMazeS4G1", "--methods", "leap", "adaptformer", "--jobs", "2",
         "--dry-run")
    out = capsys.readouterr().out.splitlines()
    trains = [ln for ln in out if ln.startswith("train ")]
    assert "maze.yaml + configs/methods/adaptformer.yaml" in trains[0] and "local.yaml" in trains[-1]
    want = bm.packed_wall_minutes([bm.jobs.expected_minutes(s, minutes) for s, _ in
                                   bm.scheduler.longest_first(bm.training_groups(jobs), minutes)], 2)
    assert f"expected wall time ~{want / 60:.1f} h with --jobs 2" in out[-1]


def test_table2_summary_is_over_training_seeds_with_paired_drops():
    """Mean over seeds with the standard error of the mean; the drop paired over the seeds both have."""
    def e(method, seed, success):
        return {"env": "GoToSeqS5R2", "method": method, "stochastic": False, "planner": "paper",
                "train_seed": seed, "success_mean": success, "command": "cmd"}

    rows = [e("adaptformer", 0, 0.6), e("adaptformer", 1, 0.8), e("adaptformer", 2, 0.7),
            e("no_entropy", 0, 0.5), e("no_entropy", 1, 0.5), e("no_entropy", 2, 0.6), e("no_gc", 1, 0.4)]
    by = {r["method"]: r for r in bm.tables.seed_summary(rows)}
    assert by["adaptformer"]["success_mean"] == pytest.approx(0.7)
    assert by["adaptformer"]["success_se"] == pytest.approx(0.1 / 3 ** 0.5)  # std 0.1 over 3 seeds
    assert by["no_entropy"]["drop_mean"] == pytest.approx(0.5 / 3)  # (0.1 + 0.3 + 0.1) / 3
    diffs = [0.1, 0.3, 0.1]
    m = sum(diffs) / 3
    assert by["no_entropy"]["drop_se"] == pytest.approx((sum((d - m) ** 2 for d in diffs) / 2 / 3) ** 0.5)
    assert by["no_gc"]["drop_seeds"] == [1] and by["no_gc"]["drop_mean"] == pytest.approx(0.4)
    assert by["no_gc"]["drop_se"] is None  # one seed: no spread to report
    md = bm.tables.table2_markdown(rows, "cmd")
    assert "| GoToSeqS5R2 | paper | w/o entropy | 3 | 53.3 ± 3.3 (38 ± 2 %) | 16.7 ± 6.7 (paper 7 ± 3 %) |" in md
    # an ablation's seeds trained from different configs' text: listed, no mean or drop
    for r, d in zip(rows[3:6], ("aaaa1111", "aaaa1111", "bbbb2222")):
        r["configs"] = d
    assert bm.tables.seed_summary(rows)[1]["mixed_configs"] == ["aaaa1111", "aaaa1111", "bbbb2222"]
    md = bm.tables.table2_markdown(rows, "cmd")
    assert ("| GoToSeqS5R2 | paper | w/o entropy | 3 | seeds trained from different configs (aaaa1111, aaaa1111, "
            "bbbb2222) (38 ± 2 %) | - | 50, 50, 60 |") in md


def test_a_fresh_work_folder_resumes_from_the_rows_written_to_out(fake, capsys):
    """Rows committed to --out as a study goes are its cache of record: with an empty work folder the
    same command evaluates only the rows the table lacks (same settings and configs digest)."""
    calls, tmp = fake
    args = ("--rows", "GoToObjMazeS4G1", "--methods", "leap", "leap_no_gc", "--episodes", "3")
    _run(tmp, *args)
    shutil.rmtree(tmp / "work")
    rows = json.loads((tmp / "out" / "table1.json").read_text())["rows"]
    (tmp / "out" / "table1.json").write_text(json.dumps({"rows": rows[:1], "command": "x"}))  # leap only
    capsys.readouterr()
    _run(tmp, *args, "--dry-run")
    out = capsys.readouterr().out
    assert f"GoToObjMazeS4G1__leap__det.json (in {tmp / 'out'}'s table)" in out
    assert "1 evaluations (1 to run)" in out.replace("2 evaluations", "1 evaluations") and "leap_no_gc" in out
    calls["train"].clear(), calls["eval"].clear()
    _run(tmp, *args)
    assert calls["eval"] == [("GoToObjMazeS4G1", "maze__leap_no_gc", 0.0)]
    assert (tmp / "work" / "rows" / "1" / "GoToObjMazeS4G1__leap__det.json").exists()
    calls["eval"].clear()
    _run(tmp, *args[:-1], "4")  # other settings: the written row does not serve
    assert len(calls["eval"]) == 2
    # the written rows serve even where the work folder's current rows are of other settings (those
    # are set aside, as an evaluation would): a work folder that never held the written ones
    table3 = tmp / "table3.json"
    _run(tmp, *args)
    shutil.copy(tmp / "out" / "table1.json", table3)
    _run(tmp, *args[:-1], "4")
    rows_dir = tmp / "work" / "rows" / "1"
    for f in rows_dir.glob("*@*.json"):
        f.unlink()
    shutil.copy(table3, tmp / "out" / "table1.json")
    calls["eval"].clear()
    _run(tmp, *args)
    assert calls["eval"] == []
    assert len(list(rows_dir.glob("GoToObjMazeS4G1__leap__det@*.json"))) == 1  # the episodes-4 row, kept
    assert json.loads((rows_dir / "GoToObjMazeS4G1__leap__det.json").read_text())["settings"]["episodes"] == 3


# ------------------------------------------------------------------ --profile
PAPER_PROFILE = REPO / "configs" / "profiles" / "paper.yaml"


def test_profile_dry_run_names_it_and_plans_the_extra_config(fake, capsys):
    """--profile profiles/paper: the dry run names the profile and plans each training with the profile's
    --config after the method overlay, in a run folder of its own; every spelling of the shipped
    profile is the same plan."""
    calls, tmp = fake
    args = ("--rows", "GoToObjMazeS4G1", "--methods", "leap")
    plain = _dry(tmp, capsys, *args)
    assert plain[0].startswith("train configs/maze.yaml + configs/methods/leap.yaml [")
    assert plain[0].split(" -> ")[1] == str(tmp / "work" / "train" / "maze__leap")
    lines = _dry(tmp, capsys, *args, "--profile", "profiles/paper")
    assert len(lines) == 4 and lines[0].startswith("profile profiles/paper: ")
    assert "--config configs/profiles/paper.yaml after its method overlay" in lines[0]
    assert lines[1].startswith("train configs/maze.yaml + configs/methods/leap.yaml + configs/profiles/paper.yaml [")
    tagged = bm.run_dir(tmp / "work", bm.TrainSpec("maze", "leap", profile=PAPER_PROFILE),
                        bm.Settings(profile=PAPER_PROFILE))
    assert lines[1].split(" -> ")[1] == str(tagged) != str(tmp / "work" / "train" / "maze__leap")
    assert lines[2].startswith("  evaluate GoToObjMazeS4G1__leap__det -> ")
    for spelling in ("paper", "configs/profiles/paper.yaml", str(PAPER_PROFILE), "./configs/profiles/paper.yaml"):
        assert _dry(tmp, capsys, *args, "--profile", spelling) == lines
    assert bm.resolve_profile("paper") == PAPER_PROFILE.resolve()
    assert bm.profile_label(bm.resolve_profile("configs/profiles/paper.yaml")) == "profiles/paper"
    parsed = bm.build_parser().parse_args([*args, "--profile", "paper"])
    jobs = bm.plan_jobs("1", parsed.rows, parsed.methods, planners=["config"], seeds=[0],
                        profile=bm.resolve_profile("paper"))
    assert [j.train.configs[-1] for j in jobs] == [PAPER_PROFILE.resolve()]
    assert calls == {"train": [], "eval": [], "presets": []}


def test_profiled_trainings_get_the_profile_after_the_overlay_and_record_it(fake, capsys):
    """A profiled run trains and evaluates apart from the unprofiled one (neither reuses the other's
    training or row, and rerunning either is cached); its rows record the profile, the markdown's
    settings line names it, and each row's command and each --jobs child pass it on."""
    calls, tmp = fake
    args = ("--rows", "GoToObjMazeS4G1", "--methods", "leap")
    _run(tmp, *args)
    _run(tmp, *args, "--profile", "profiles/paper")
    assert (len(calls["train"]), len(calls["eval"])) == (2, 2)  # the cached unprofiled run is not reused
    _run(tmp, *args, "--profile", "paper")
    assert (len(calls["train"]), len(calls["eval"])) == (2, 2)  # the profiled one is
    row = json.loads((tmp / "out" / "table1.json").read_text())["rows"][0]
    assert row["profile"] == "configs/profiles/paper.yaml" and row["settings"]["profile"] == "profiles/paper"
    assert row["configs"] == bm.TrainSpec("maze", "leap", profile=PAPER_PROFILE).digest()
    assert row["command"].endswith("--train-seeds 0 --profile profiles/paper --work " + str(tmp / "work")
                                   + " --out " + str(tmp / "out"))
    assert "Settings: epochs of the config, profile profiles/paper." in (tmp / "out" / "table1.md").read_text()
    capsys.readouterr()
    _run(tmp, *args)  # the unprofiled row comes back from where the profiled run set it aside
    out = capsys.readouterr().out
    assert (len(calls["train"]), len(calls["eval"])) == (2, 2) and "cached GoToObjMazeS4G1__leap__det" in out
    row = json.loads((tmp / "out" / "table1.json").read_text())["rows"][0]
    assert row["profile"] is None and "profile" not in row["settings"]
    assert row["configs"] == bm.TrainSpec("maze", "leap").digest()
    assert "profile" not in (tmp / "out" / "table1.md").read_text().split("Settings:")[1].splitlines()[0]
    # a profiled run into the unprofiled run's --out names the row it replaces
    _run(tmp, *args, "--profile", "paper")
    assert "trained with profile none (this run: profiles/paper)" in capsys.readouterr().out
    configs = json.loads(next((tmp / "work" / "train").glob("maze__leap__*/configs.json")).read_text())
    assert configs["profile"] == "configs/profiles/paper.yaml"
    # --jobs: each child gets the profile and plans the same trainings
    parsed = bm.build_parser().parse_args([*args, "--planners", "config", "--profile", "paper", "--jobs", "2"])
    settings = bm.main._settings(parsed)
    jobs = bm.plan_jobs("1", parsed.rows, parsed.methods, planners=["config"], seeds=[0], profile=settings.profile)
    (spec, group), = bm.training_groups(jobs)
    child = bm.build_parser().parse_args(bm.group_argv(parsed, settings, spec, group))
    assert child.profile == ["profiles/paper"]
    child_settings = bm.main._settings(child)
    assert child_settings.eval_settings() == settings.eval_settings()
    assert child_settings.train_tag() == settings.train_tag()
    assert bm.plan_jobs(child.table, child.rows, child.methods, child.demos, child.planners, child.train_seeds,
                        profile=child_settings.profile) == group


def test_fit_gets_the_profile_after_the_method_overlay(fake_fit, tmp_path):
    """The fit subprocess of a profiled training is given the row config, the method overlay, the profile
    and the run folder's overlay, in that order (the command is recorded); without one, the first two."""
    seen = fake_fit

    def configs(cmd):
        return [cmd[i + 1] for i, a in enumerate(cmd) if a == "--config"]

    spec = bm.TrainSpec("maze", "leap", profile=bm.resolve_profile("profiles/paper"))
    info = bm.train(spec, tmp_path / "run", bm.Settings(profile=spec.profile), progress=False)
    overlay = str(tmp_path / "run" / "overlay.yaml")
    assert configs(seen["cmd"]) == ["configs/maze.yaml", "configs/methods/leap.yaml", "configs/profiles/paper.yaml",
                                    overlay]
    assert "--config configs/methods/leap.yaml --config configs/profiles/paper.yaml --config" in info["fit_command"]
    bm.train(bm.TrainSpec("maze", "leap"), tmp_path / "run", bm.Settings(), progress=False)
    assert configs(seen["cmd"]) == ["configs/maze.yaml", "configs/methods/leap.yaml", overlay]


def test_cache_keys_without_profile_are_unchanged_and_a_profile_changes_them(tmp_path):
    """The keys of a training and its rows without --profile are those made before the option existed
    (so existing caches keep working): the configs digest hashes the row config and the overlay alone,
    the run folder, the settings tag and the row's settings are as before. A profile changes the
    digest (its text), the run folder and the row's settings; an edit of its text changes the digest."""
    import hashlib

    spec = bm.TrainSpec("maze", "leap")
    h = hashlib.sha1()
    for path in (REPO / "configs" / "maze.yaml", REPO / "configs" / "methods" / "leap.yaml"):
        h.update(path.read_bytes() + b"\0")
    assert spec.digest() == h.hexdigest()[:8] == bm.TrainSpec("maze", "leap", profile=None).digest()
    assert spec.configs == (spec.row_config, spec.overlay)
    profiled = bm.TrainSpec("maze", "leap", profile=bm.resolve_profile("profiles/paper"))
    h.update(PAPER_PROFILE.read_bytes() + b"\0")
    assert profiled.digest() == h.hexdigest()[:8] != spec.digest()
    copy = tmp_path / "paper.yaml"
    copy.write_text(PAPER_PROFILE.read_text().replace("value_iteration: 0 ", "value_iteration: 20"))
    assert bm.TrainSpec("maze", "leap", profile=bm.resolve_profile(str(copy))).digest() not in (
        spec.digest(), profiled.digest())

    job = bm.Job("1", "GoToObjMazeS4G1", "leap", False, spec)
    plain = bm.Settings()
    assert plain.train_tag() == "" and bm.run_dir(tmp_path, spec, plain) == tmp_path / "train" / "maze__leap"
    base = plain.eval_settings()
    assert base == {"episodes": None, "starts": None, "seeds": None, "epochs": None, "overrides": [], "val_maps": None}
    assert bm.settings_tag(base) == "505b8ae7"
    # a config-planner row adds the PlannerConfig defaults changed since rows were cached (by design stale)
    want = bm.jobs.job_settings(plain, job)
    assert want == {**base, "planner_defaults": {"energy": "window", "accept": "always"}}
    assert bm.Settings(epochs=10, overrides=("model.subgoal_dropout=0.5",)).train_tag() == "686d2636"
    assert job.key == "GoToObjMazeS4G1__leap__det"

    with_profile = bm.Settings(profile=profiled.profile)
    assert with_profile.train_tag() not in ("", plain.train_tag())
    assert bm.run_dir(tmp_path, profiled, with_profile) != bm.run_dir(tmp_path, spec, plain)
    assert bm.Settings(epochs=10, overrides=("model.subgoal_dropout=0.5",), profile=profiled.profile).train_tag() \
        != "686d2636"
    mine = bm.jobs.job_settings(with_profile, bm.Job("1", "GoToObjMazeS4G1", "leap", False, profiled))
    assert mine == {**want, "profile": "profiles/paper"} and bm.settings_tag(mine) != bm.settings_tag(want)


@pytest.mark.parametrize("value, says", [
    ("papr", "did you mean paper?"),
    ("profiles/nope", "no shipped profile of that name"),
    ("maze", "is a row config, not a config overlay"),
    ("configs/maze.yaml", "is a row config, not a config overlay"),
    ("configs/planners/paper.yaml", "is no fit config, not a config overlay"),
    ("NOT_A_MAPPING", "holds no mapping of config keys"),
    ("BROKEN_YAML", "cannot read"),
])
def test_a_bad_profile_is_one_line(monkeypatch, capsys, tmp_path, value, says):
    from adaptformer.cli import main

    monkeypatch.chdir(REPO)
    (tmp_path / "list.yaml").write_text("- a\n- b\n")
    (tmp_path / "broken.yaml").write_text("model: {d_model: [\n")
    files = {"NOT_A_MAPPING": str(tmp_path / "list.yaml"), "BROKEN_YAML": str(tmp_path / "broken.yaml")}
    value = files.get(value, value)
    with pytest.raises(SystemExit) as exc:
        main(["benchmark", "--rows", "GoToObjMazeS4G1", "--methods", "leap", "--profile", value, "--dry-run",
              "--work", str(tmp_path / "work")])
    assert exc.value.code == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert len(err.splitlines()) == 1 and f"--profile {value}: " in err and says in err, err
    if "shipped profile" in says or "config overlay" in says:
        assert "profiles/paper" in err
    assert captured.out == "" and not (tmp_path / "work").exists()


def test_one_profile_only(monkeypatch, capsys):
    from adaptformer.cli import main

    monkeypatch.chdir(REPO)
    with pytest.raises(SystemExit) as exc:
        main(["benchmark", "--profile", "paper", "--profile", "profiles/paper", "--dry-run"])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and len(err.splitlines()) == 1 and "--profile takes one profile" in err


@pytest.mark.slow
def test_end_to_end_tiny_benchmark_with_the_paper_profile(tmp_path):
    """The real CLI with --profile profiles/paper: the fit accepts the profile after the method overlay
    (its planner_overrides included), the row records it, a rerun is served from cache."""
    env = {**os.environ, "ADAPTFORMER_DATA": str(tmp_path / "data")}
    cmd = [sys.executable, "-m", "adaptformer.cli", "benchmark", "--table", "1", "--rows", "GoToObjMazeS4G1",
           "--methods", "leap", "--profile", "profiles/paper", *_tiny(tmp_path)]
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    rows = json.loads((tmp_path / "out" / "table1.json").read_text())["rows"]
    assert [(r["env"], r["method"], r["profile"]) for r in rows] == [("GoToObjMazeS4G1", "leap",
                                                                      "configs/profiles/paper.yaml")]
    fit_log = next((tmp_path / "work" / "train").glob("maze__leap__*/fit.log")).read_text()
    assert "--config configs/methods/leap.yaml --config configs/profiles/paper.yaml --config" in fit_log
    again = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and "cached GoToObjMazeS4G1__leap__det" in again.stdout
