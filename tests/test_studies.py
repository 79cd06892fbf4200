"""The study commands on small synthetic results: `adaptformer compare` (tables from results.json /
table1.json files and a study's compare.yaml), `adaptformer replay` (traces of saved episodes) and
`adaptformer probe` (goal tokens at every replan), and their one-line errors for bad inputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from adaptformer.cli import main


def _episode(seed: int, success: bool, env: str = "GoToObjMazeS4G2", length: int = 10, start: int = 0) -> dict:
    return {"env_id": env, "seed": seed, "start_index": start, "group": seed, "success": success, "length": length,
            "optimal_length": 5, "stalls": 2, "noops": 1, "turns_wasted": 1, "reward": float(success),
            "mission": "go to the red ball", "actions": [0] * length}


def _results(folder: Path, successes: list[bool], env: str = "GoToObjMazeS4G2", command: str = "adaptformer test x",
             split: str = "val", stochastic: float = 0.0) -> Path:
    """A results.json as `adaptformer test` writes it: one map per episode, its summary computed here."""
    from types import SimpleNamespace

    from adaptformer.evaluation.metrics import summarize

    eps = [_episode(500_000 + i, ok, env) for i, ok in enumerate(successes)]
    name = env if not stochastic else f"{env} (stochastic {stochastic:g})"
    folder.mkdir(parents=True, exist_ok=True)
    meta = {"command": f"{command} --out {folder}", "split": split, "stochastic": stochastic}
    data = {"meta": meta, "summaries": {name: summarize([SimpleNamespace(**e) for e in eps])}, "episodes": {name: eps}}
    (folder / "results.json").write_text(json.dumps(data))
    return folder


def _run(args, capsys) -> str:
    main(args)
    return capsys.readouterr().out


def _error(args, capsys) -> str:
    """The one stderr line of a command that fails on its input (exit code 2)."""
    with pytest.raises(SystemExit) as exc:
        main(args)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert exc.value.code == 2 and len(lines) == 1 and lines[0].startswith("adaptformer: error: "), err
    return lines[0]


def _table_rows(text: str) -> dict[str, list[str]]:
    """First cell -> the other cells of each markdown table row."""
    rows = {}
    for line in text.splitlines():
        if line.startswith("| ") and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows[cells[0]] = cells[1:]
    return rows


def test_compare_paths_by_setting(tmp_path, capsys):
    a = _results(tmp_path / "a", [True, False, True, True], command="adaptformer test --ckpt A")
    b = _results(tmp_path / "b", [False, False, True, False], command="adaptformer test --ckpt B")
    rows = _table_rows(_run(["compare", str(a), str(b / "results.json")], capsys))
    assert rows[str(a)][:2] == ["75.0", "4"] and rows[str(b)][:2] == ["25.0", "4"]
    assert rows[str(a)][-1] == "`adaptformer test --ckpt A`"  # the command, without its --out
    c = _results(tmp_path / "c", [True], command="adaptformer test --ckpt C")
    meta = json.loads((c / "results.json").read_text())
    meta["meta"]["command"] += " --overwrite --preset extended --samples 8"  # options after --out stay
    (c / "results.json").write_text(json.dumps(meta))
    rows = _table_rows(_run(["compare", str(c)], capsys))
    assert rows[str(c)][-1] == "`adaptformer test --ckpt C --overwrite --preset extended --samples 8`"
    # a folder without results of its own: one entry per sub-folder holding one
    rows = _table_rows(_run(["compare", str(tmp_path), "--digits", "0"], capsys))
    assert rows["a"][0] == "75" and rows["b"][0] == "25"


def test_compare_by_env_with_paper_and_table1(tmp_path, capsys):
    _results(tmp_path / "det", [True, True, False, True], env="GoToLocalS8N7G2", split="test")
    _results(tmp_path / "noisy", [True, False], env="GoToLocalS8N7G2", split="test", stochastic=0.2)
    rows = [{"env": "GoToLocalS8N7G2", "method": m, "stochastic": False, "success_mean": v, "episodes": 250,
             "command": f"adaptformer benchmark --methods {m}"} for m, v in (("leap", 0.5), ("adaptformer", 0.9))]
    (tmp_path / "t1").mkdir()
    (tmp_path / "t1" / "table1.json").write_text(json.dumps({"rows": rows}))
    (tmp_path / "compare.yaml").write_text(
        "by: env\npaper: [adaptformer, leap]\nepisodes: true\nentries:\n"
        "  - {label: ours, paths: [det, noisy]}\n  - {label: LEAP, path: t1, method: leap}\n")
    out = _run(["compare", str(tmp_path)], capsys).splitlines()
    assert out[0] == "| row | actions | ours | LEAP | paper (Ours / LEAP) | episodes |"
    assert out[2:] == ["| GoToLocalS8N7G2 | deterministic | 75.0 | 50.0 | 98/88 | 4 |",
                       "| GoToLocalS8N7G2 | stochastic 0.2 | 50.0 | - | 98/95 | 2 |"]


def test_compare_table1_rows_of_one_planner_preset(tmp_path, capsys):
    """A table1.json with rows of both presets: --planner (or a study entry's planner) keeps that
    preset's rows, so one planner's numbers are not hidden under the other's."""
    rows = [{"env": "GoToLocalS8N7G2", "method": "adaptformer", "stochastic": False, "success_mean": v,
             "episodes": 250, "planner": pl, "command": f"adaptformer benchmark --planners {pl}"}
            for pl, v in (("paper", 0.75), ("extended", 1.0))]
    (tmp_path / "t1").mkdir()
    (tmp_path / "t1" / "table1.json").write_text(json.dumps({"rows": rows}))
    paper = _run(["compare", str(tmp_path / "t1"), "--planner", "paper"], capsys)
    extended = _run(["compare", str(tmp_path / "t1"), "--planner", "extended"], capsys)
    assert "| 75.0 |" in paper and "| 100.0 |" not in paper
    assert "| 100.0 |" in extended and "| 75.0 |" not in extended
    (tmp_path / "compare.yaml").write_text(
        "by: env\nentries:\n  - {label: paper, path: t1, planner: paper}\n  - {label: extended, path: t1, planner: extended}\n")
    out = _run(["compare", str(tmp_path)], capsys).splitlines()
    assert out[2] == "| GoToLocalS8N7G2 | deterministic | 75.0 | 100.0 |"


def test_study_pairs_first_maps_and_out(tmp_path, capsys):
    _results(tmp_path / "base", [True, False, False, True, False])
    _results(tmp_path / "new", [True, True, True, False, False])
    (tmp_path / "compare.yaml").write_text(
        "title: A study\ntables:\n"
        "  - count: maps\n    entries:\n      - {path: base, label: without}\n      - {path: new, label: with}\n"
        "    pairs:\n      - {a: base, b: new}\n"
        "  - intro: The first 2 maps.\n    columns: [success, episodes]\n"
        "    entries:\n      - {path: new, label: with, maps: 2}\n")
    out_file = tmp_path / "table.md"
    out = _run(["compare", str(tmp_path / "compare.yaml"), "--out", str(out_file)], capsys)
    assert out_file.read_text() == out and out.startswith("# A study\n")
    rows = _table_rows(out)
    assert out.splitlines()[2].startswith("| planner setting | success % (5 maps) | SPL |")
    assert rows["without"][0] == "40.0"
    assert "- GoToObjMazeS4G2: 5 episodes, with against without: won 2, lost 1" in out.splitlines()
    assert rows["with"] == ["100.0", "2"]  # the second table: maps 500000 and 500001, both successes


def test_compare_errors_are_one_line(tmp_path, capsys):
    missing = tmp_path / "nothing" / "results.json"
    assert f"{missing} does not exist" in _error(["compare", str(missing)], capsys)
    bad = tmp_path / "bad" / "results.json"
    bad.parent.mkdir()
    bad.write_text('{"summaries": ')
    assert "is not valid JSON" in _error(["compare", str(bad)], capsys)
    other = tmp_path / "other.json"
    other.write_text('{"x": 1}')
    assert "holds neither `summaries`" in _error(["compare", str(other)], capsys)
    (tmp_path / "empty").mkdir()
    assert "holds no results.json or table1.json" in _error(["compare", str(tmp_path / "empty")], capsys)
    study = tmp_path / "study"
    _results(study / "a", [True])
    (study / "compare.yaml").write_text("entries:\n  - {path: a, colour: red}\n")
    assert "unknown key(s) ['colour']" in _error(["compare", str(study)], capsys)
    (study / "compare.yaml").write_text("entries:\n  - {path: a}\npairs:\n  - {a: a, b: z}\n")
    assert "each must name an entry" in _error(["compare", str(study)], capsys)
    (study / "compare.yaml").write_text("entries: [\n")
    assert "is not valid YAML" in _error(["compare", str(study)], capsys)
    (study / "compare.yaml").write_text("entries:\n  - {path: a}\n")
    assert "edit it instead" in _error(["compare", str(study), "--by", "env"], capsys)


def _multiroom(folder: Path) -> Path:
    """Two MultiRoom runs: four left turns in place (a turn loop), and two right turns."""
    eps = [{**_episode(3, False, "MultiRoomN2S4", 4), "actions": [0, 0, 0, 0]},
           {**_episode(4, True, "MultiRoomN2S4", 2), "actions": [1, 1]}]
    folder.mkdir(parents=True, exist_ok=True)
    data = {"meta": {}, "summaries": {"MultiRoomN2S4": {"episodes": 2}}, "episodes": {"MultiRoomN2S4": eps}}
    (folder / "results.json").write_text(json.dumps(data))
    return folder


def test_replay_traces(tmp_path, capsys):
    folder = _multiroom(tmp_path / "mr")
    loops = _run(["replay", str(folder), "--trace", "loops"], capsys).splitlines()
    assert loops[0] == "successful runs: 1, 0 with a loop, 0.0 loops per run"
    assert loops[1] == "failed runs: 1, 1 with a loop, 1.0 loops per run"
    assert loops[2].startswith("longest stay in one cell of a failed run: 4 steps (seed 3,")
    rooms = _run(["replay", str(folder / "results.json"), "--trace", "rooms"], capsys)
    assert rooms.startswith("2 runs; success: 1, failed: door ")
    doors = _run(["replay", str(folder), "--trace", "doors"], capsys)
    assert doors.startswith("2 runs; failed: 1, ")


def test_replay_errors_are_one_line(tmp_path, capsys):
    assert "does not exist" in _error(["replay", str(tmp_path / "none"), "--trace", "loops"], capsys)
    folder = _multiroom(tmp_path / "mr")
    assert "no episodes of KeyCorridorS3R3, only of MultiRoomN2S4" in _error(
        ["replay", str(folder), "--trace", "key", "--env", "KeyCorridorS3R3"], capsys)
    two = _results(tmp_path / "two", [True], env="GoToObjMazeS4G1")
    data = json.loads((two / "results.json").read_text())
    data["episodes"]["GoToObjMazeS4G2"] = data["episodes"]["GoToObjMazeS4G1"]
    (two / "results.json").write_text(json.dumps(data))
    assert "pass --env with one of them" in _error(["replay", str(two), "--trace", "doors"], capsys)


def test_subgoal_classify_on_a_corridor():
    from adaptformer.evaluation.probe import classify, distances

    grid = np.zeros((6, 4, 3), dtype=np.int64)
    grid[..., 0] = 2  # walls
    grid[1:5, 1, 0] = 1  # corridor (1, 1) .. (4, 1)
    grid[1, 2, 0] = 1  # a dead end below its first cell
    assert distances(grid, (1, 1))[4, 1] == 3 and distances(grid, (1, 1))[0, 0] == -1
    assert classify(grid, (1, 1), (4, 1), (3, 1)) == "path"
    assert classify(grid, (1, 1), (4, 1), (1, 1)) == "own"
    assert classify(grid, (2, 1), (4, 1), (1, 2)) == "farther"
    grid[3, 1, 0] = 2  # the corridor walled off: the goal is unreachable
    assert classify(grid, (1, 1), (4, 1), (2, 1)) == "farther"


@pytest.fixture(autouse=True)
def keep_threads():
    """The commands set torch's thread count (the planner's one thread): the next test gets its own back."""
    import torch

    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def tiny_ckpt(data_root, tmp_path_factory) -> Path:
    from conftest import make_datamodule, make_module, make_trainer

    dm = make_datamodule(data_root)
    m = make_module(vocab_size=dm.vocab_size)
    run = tmp_path_factory.mktemp("probe_ckpt")
    trainer = make_trainer(limit_train_batches=2, default_root_dir=str(run))
    trainer.fit(m, datamodule=dm)
    trainer.save_checkpoint(run / "tiny.ckpt", weights_only=False)
    return run / "tiny.ckpt"


def test_probe_oracle_goals_are_remaining_goals(tiny_ckpt, capsys):
    out = _run(["probe", "--ckpt", str(tiny_ckpt), "--env", "GoToLocalS8N7G2", "--measure", "goals",
                "--maps", "1", "--planner", "goal_source=oracle"], capsys)
    # the oracle conditions on the env's own remaining goals, so every replan's slot 0 is one
    assert out.startswith("GoToLocalS8N7G2: 1 episodes, ") and out.rstrip().endswith(
        "slot-0 goal is a remaining goal in 100.0%, some goal is in 100.0%"), out


def test_probe_errors_are_one_line(tmp_path, capsys):
    assert "--maps must be >= 1" in _error(["probe", "--ckpt", "x.ckpt", "--env", "GoToLocalS8N7G2", "--measure",
                                            "goals", "--maps", "0"], capsys)
    line = _error(["probe", "--ckpt", "x.ckpt", "--env", "Nowhere", "--measure", "goals"], capsys)
    assert "unknown environment 'Nowhere'" in line


def test_probe_actions_is_the_distribution_step_0_is_sampled_from(tiny_ckpt, capsys):
    """The action probabilities of a pass: E softmax(z) for the Gaussian head (a proper distribution,
    entropy within [0, ln 6]); the categorical head's softmax(mu); the command reports every replan."""
    import math
    import types

    import torch

    from adaptformer.evaluation.probe import step0_action_probs

    mu = torch.tensor([[[4.0, 0.0, 0.0, 0.0, 0.0, 0.0]]])
    cat = step0_action_probs(types.SimpleNamespace(action_mean=mu, action_logvar=None))
    assert torch.allclose(cat, torch.softmax(mu[:, 0].double(), -1))
    wide = step0_action_probs(types.SimpleNamespace(action_mean=mu, action_logvar=torch.full_like(mu, 4.0)))
    assert torch.allclose(wide.sum(-1), torch.ones(1, dtype=torch.float64))
    assert wide[0, 0] < cat[0, 0]  # logit noise moves mass to the other actions
    out = _run(["probe", "--ckpt", str(tiny_ckpt), "--env", "GoToLocalS8N7G2", "--measure", "actions",
                "--maps", "1"], capsys)
    assert out.startswith("GoToLocalS8N7G2: 1 episodes, ") and "replans; step-0 action entropy " in out, out
    h = float(out.split("step-0 action entropy ")[1].split(" nats")[0])
    assert 0.0 <= h <= math.log(6) + 1e-6 and "toggle" in out


def test_probe_plans_checks_transitions_against_the_env_s_own_steps(tiny_ckpt, capsys):
    """next_pose is MiniGrid's step for poses: every transition of a random walk in a real env follows
    it; a plan that jumps or walks into a wall does not; the command reports every replan's plan."""
    from adaptformer import envs
    from adaptformer.evaluation.probe import next_pose, plan_transitions

    env = envs.make_env("GoToObjMazeS4G2")
    env.reset(seed=5)
    rng = np.random.default_rng(0)
    acts, pos, dirs = [], [], []
    for _ in range(60):
        st = envs.extract_state(env)
        a = int(rng.choice([0, 1, 2, 2, 2, 3, 5]))
        assert next_pose(st["grid"], st["pos"], st["direction"], a) == _pose_after(env, a)
        acts.append(a), pos.append(st["pos"]), dirs.append(st["direction"])
    grid = np.zeros((4, 3, 3), dtype=np.int64)
    grid[..., 0] = 2
    grid[1:3, 1, 0] = 1  # two free cells (1, 1), (2, 1)
    ok_plan = (np.array([2, 1, 0]), np.array([[1, 1], [2, 1], [2, 1], [2, 1]]), np.array([0, 0, 1, 0]), 4)
    assert plan_transitions(grid, ok_plan) == (3, 3)
    bad = (np.array([2, 2]), np.array([[1, 1], [2, 1], [3, 1]]), np.array([0, 0, 0]), 3)  # into the wall
    assert plan_transitions(grid, bad) == (1, 2)
    out = _run(["probe", "--ckpt", str(tiny_ckpt), "--env", "GoToLocalS8N7G2", "--measure", "plans",
                "--maps", "1"], capsys)
    assert out.startswith("GoToLocalS8N7G2: 1 episodes, ") and "of the transitions follow the dynamics" in out, out


def test_value_descent_on_a_corridor_with_a_door():
    """The map's best neighbour against BFS steps to the goal, every door passable; a closed door on the
    way is "behind a closed door"; a map that rises toward the goal has rank correlation 1."""
    from adaptformer.evaluation.probe import DOOR, distances, value_descent

    grid = np.zeros((7, 3, 3), dtype=np.int64)
    grid[..., 0] = 2
    grid[1:6, 1, 0] = 1  # corridor (1, 1) .. (5, 1)
    good = np.zeros((7, 3))
    good[1:6, 1] = -np.abs(np.arange(1, 6) - 5)  # minus the steps to (5, 1)
    down, now, corr = value_descent(grid, good, (2, 1), (5, 1))
    assert down and now and corr == pytest.approx(1.0)  # numpy's corrcoef: 1 to rounding
    assert value_descent(grid, -good, (2, 1), (5, 1))[0] is False  # falls toward the goal: the wrong way
    assert value_descent(grid, good, (5, 1), (5, 1)) is None  # on the goal: nothing to descend
    grid[3, 1] = (DOOR, 0, 2)  # a locked door between agent and goal
    assert distances(grid, (5, 1))[2, 1] == -1 and distances(grid, (5, 1), doors="all")[2, 1] == 3
    down, now, _ = value_descent(grid, good, (2, 1), (5, 1))
    assert down and not now


def test_probe_values_reads_the_model_s_own_maps(data_root, tmp_path, capsys):
    from conftest import make_datamodule, make_module, make_trainer

    dm = make_datamodule(data_root)
    m = make_module(vocab_size=dm.vocab_size, value_iteration=4)
    trainer = make_trainer(limit_train_batches=1, default_root_dir=str(tmp_path))
    trainer.fit(m, datamodule=dm)
    trainer.save_checkpoint(tmp_path / "maps.ckpt", weights_only=False)
    out = _run(["probe", "--ckpt", str(tmp_path / "maps.ckpt"), "--env", "GoToLocalS8N7G2", "--measure", "values",
                "--maps", "1", "--planner", "goal_source=oracle"], capsys)
    # the oracle's slot 0 is a remaining goal, and either side of GoToLocal's "and" can be taken next
    assert out.startswith("GoToLocalS8N7G2: 1 episodes, ") and "can take next in 100.0%" in out, out
    assert "rank correlation of the map with minus the distance " in out


def test_probe_values_needs_a_model_with_maps(tiny_ckpt, capsys):
    line = _error(["probe", "--ckpt", str(tiny_ckpt), "--env", "GoToLocalS8N7G2", "--measure", "values",
                   "--maps", "1"], capsys)
    assert "this model has no value maps" in line and "model.value_iteration" in line


def _pose_after(env, action):
    env.step(action)
    u = env.unwrapped
    return (int(u.agent_pos[0]), int(u.agent_pos[1])), int(u.agent_dir)


def test_probe_training_prints_the_run_s_logged_curves(tmp_path, capsys):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "last.ckpt").write_bytes(b"")  # the curves are read beside it, not from it
    (run / "logs" / "version_0").mkdir(parents=True)
    (run / "logs" / "version_0" / "metrics.csv").write_text(
        "epoch,step,train/d_accuracy_epoch,train/lambda1_epoch,val/success\n"
        "0,10,0.61,0.05,\n0,10,,,\n1,20,0.55,0.0001,\n1,20,,,0.9\n")
    out = _run(["probe", "--ckpt", str(run), "--measure", "training"], capsys)
    lines = out.strip().splitlines()
    assert "D acc logged" in lines[0] and "D(real) not logged" in lines[0]
    assert lines[1] == "epoch | D acc | lambda1 | val success"
    assert lines[2] == "0 | 0.61 | 0.05 | " and lines[3] == "1 | 0.55 | 0.0001 | 0.9"
    (run / "logs" / "version_0" / "metrics.csv").unlink()
    assert "no logs/version_*/metrics.csv beside" in _error(["probe", "--ckpt", str(run), "--measure", "training"],
                                                            capsys)
    assert "give the env with --env ID" in _error(["probe", "--ckpt", str(run), "--measure", "plans"], capsys)


def test_test_preset_is_the_planner_under_the_flags(tiny_ckpt, tmp_path, capsys):
    import json

    _run(["test", "--ckpt", str(tiny_ckpt), "--env", "GoToLocalS8N7G2", "--episodes", "1", "--starts", "1",
          "--preset", "extended", "--planner", "iterations=1", "--planner", "plugins.noop_explore.scope=situation",
          "--no-progress", "--out", str(tmp_path / "o")], capsys)
    meta = json.loads((tmp_path / "o" / "results.json").read_text())["meta"]
    planner = meta["planner"]
    assert meta["preset"] == "extended" and planner["iterations"] == 1
    from adaptformer.evaluation.report import code_version

    assert meta["code"] == code_version()  # the commit that evaluated them (tests/test_benchmark.py checks its form)
    assert planner["plugins"]["noop_explore"]["scope"] == "situation" and "warm_start" in planner["plugins"]
    line = _error(["test", "--ckpt", str(tiny_ckpt), "--preset", "nope", "--out", str(tmp_path / "p")], capsys)
    assert "unknown planner preset 'nope'" in line and not (tmp_path / "p").exists()


def test_perf_evaluation_times_today_against_the_preset(tiny_ckpt, tmp_path, capsys):
    """perf/evaluation.py plans the same episodes per option and writes each one's time and success."""
    import importlib.util
    import json

    repo = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("perf_evaluation", repo / "perf" / "evaluation.py")
    ev = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ev)
    assert ev.paired([0.0, 1.0, 1.0], [1.0, 1.0, 1.0])[0] == pytest.approx(1 / 3)
    ev.main(["--ckpt", str(tiny_ckpt), "--env", "GoToLocalS8N7G2", "--maps", "2", "--starts", "1",
             "--options", "today,view,preset", "--out", str(tmp_path / "t.json")])
    rows = json.loads((tmp_path / "t.json").read_text())["rows"]
    assert [r["option"] for r in rows] == ["today", "view", "preset"]
    assert rows[0]["overrides"]["energy"] == "per_step" and rows[0]["view"] and not rows[1]["view"]
    assert rows[0]["success"] == rows[1]["success"] and rows[0]["steps"] == rows[1]["steps"]  # the view changes no action
    assert all(r["wall_s"] > 0 and len(r["groups"]) == 2 for r in rows)
    assert "2/2 episodes as the first" in capsys.readouterr().out.splitlines()[2]  # the view row
    # two checkpoints: every option with each in turn, against the first's first option
    ev.main(["--ckpt", str(tiny_ckpt), "--ckpt", str(tiny_ckpt), "--env", "GoToLocalS8N7G2", "--maps", "2",
             "--starts", "1", "--options", "preset", "--out", str(tmp_path / "two.json")])
    two = json.loads((tmp_path / "two.json").read_text())["rows"]
    assert [r["checkpoint"] for r in two] == [str(tiny_ckpt)] * 2 and two[0]["steps"] == two[1]["steps"]
    out = capsys.readouterr().out
    assert "ckpt 1 preset" in out and "2/2 episodes as the first" in out and "s CPU per episode" in out
    # --preset config: the checkpoint's own settings; an option written as planner settings over them
    ev.main(["--ckpt", str(tiny_ckpt), "--env", "GoToLocalS8N7G2", "--maps", "2", "--starts", "1", "--preset", "config",
             "--options", "preset,energy=window+accept=always", "--out", str(tmp_path / "own.json")])
    own = json.loads((tmp_path / "own.json").read_text())
    assert own["preset"] == "config" and [r["overrides"] for r in own["rows"]] == [{}, {"energy": "window", "accept": "always"}]
    for options, message in (("preset,accept=sometimes", "planner accept must be one of"),
                             ("preset,energy", "unknown option 'energy'")):
        with pytest.raises(SystemExit, match=message):
            ev.main(["--ckpt", str(tiny_ckpt), "--options", options])
    with pytest.raises(SystemExit, match="no checkpoint 'nope.ckpt'"):
        ev.main(["--ckpt", "nope.ckpt"])
    with pytest.raises(SystemExit, match="unknown planner preset 'nope'; valid presets: config, extended, paper"):
        ev.main(["--ckpt", str(tiny_ckpt), "--preset", "nope"])
    # perf/evaluation_table.py: the options over seeds, each change paired within a seed, then over seeds
    spec = importlib.util.spec_from_file_location("perf_evaluation_table", repo / "perf" / "evaluation_table.py")
    tab = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tab)
    for seed, shift in ((0, 0.0), (1, 0.5)):  # seed 1: the second option wins every map by 0.5
        data = json.loads((tmp_path / "own.json").read_text())
        data["rows"][1]["groups"] = [g + shift for g in data["rows"][0]["groups"]]
        (tmp_path / f"GoToLocalS8N7G2__tiny__s{seed}.json").write_text(json.dumps(data))
    lines = tab.table(tab.load([str(tmp_path / f"GoToLocalS8N7G2__tiny__s{s}.json") for s in (0, 1)])).splitlines()
    assert len(lines) == 4 and "| GoToLocalS8N7G2 | tiny | config | 0,1 | 2 | preset |" in lines[2]
    assert "| reference |" in lines[2] and "| +25.0 ± 25.0 |" in lines[3]  # seeds' differences 0 and 50 points
    with pytest.raises(SystemExit, match="name it ENV__METHOD__sSEED"):
        tab.load([str(tmp_path / "own.json")])


def test_replay_distance_splits_the_steps_by_the_remaining_optimum(tmp_path, capsys):
    """A shortest plan from a G2 start shortens the remaining optimum at every step, in every band of
    steps to go; a full turn in place (four lefts) before it keeps or lengthens it at the start's band."""
    from adaptformer.envs.experts import expert_episode

    best = [int(a) for a in expert_episode("GoToObjMazeS4G2", 500_000, "bfs").actions]
    n = len(best)
    assert n >= 9  # every band is visited
    eps = [{**_episode(500_000, True, length=n), "actions": best},
           {**_episode(500_000, False, length=n + 4), "actions": [0, 0, 0, 0] + best[:-1]}]
    folder = tmp_path / "maze"
    folder.mkdir()
    data = {"meta": {}, "summaries": {"GoToObjMazeS4G2": {"episodes": 2}}, "episodes": {"GoToObjMazeS4G2": eps}}
    (folder / "results.json").write_text(json.dumps(data))
    ok, failed = _run(["replay", str(folder), "--trace", "distance"], capsys).splitlines()
    assert ok == ("successful runs, by the remaining optimum before a step: 0-3 to go: 3 steps, 100.0 % shorten, "
                  "0.0 % keep, 0.0 % lengthen; 4-8 to go: 5 steps, 100.0 % shorten, 0.0 % keep, 0.0 % lengthen; "
                  f">= 9 to go: {n - 8} steps, 100.0 % shorten, 0.0 % keep, 0.0 % lengthen")
    far = failed.split(">= 9 to go: ")[1]
    steps, shorten = int(far.split(" steps")[0]), float(far.split("steps, ")[1].split(" %")[0])
    assert steps == n - 8 + 4 and shorten < 100.0  # the four turns: two at most shorten, the others do not
    assert "0-3 to go: 2 steps, 100.0 % shorten" in failed  # the plan without its last step


def test_replay_progress_counts_steps_that_shorten_the_remaining_optimum(tmp_path, capsys):
    """A shortest plan shortens the remaining optimum (BFS to what is left of the mission: both goals of
    a G2 map) on every step; a left-right pair in front of it gives a step that does not and two steps
    into poses visited before (the pair's turn back, and the plan's first step into that same pose or
    the one the pair's first turn had)."""
    from adaptformer.envs.experts import expert_episode

    best = [int(a) for a in expert_episode("GoToObjMazeS4G2", 500_000, "bfs").actions]
    eps = [{**_episode(500_000, True, length=len(best)), "actions": best},
           {**_episode(500_000, False, length=len(best) + 2), "actions": [0, 1] + best}]
    folder = tmp_path / "maze"
    folder.mkdir()
    data = {"meta": {}, "summaries": {"GoToObjMazeS4G2": {"episodes": 2}}, "episodes": {"GoToObjMazeS4G2": eps}}
    (folder / "results.json").write_text(json.dumps(data))
    n = len(best)
    ok, failed = _run(["replay", str(folder), "--trace", "progress"], capsys).splitlines()
    assert ok == (f"successful runs: 1, {n} steps; shortening the remaining optimum by one: 100.0 % (of {n} "
                  f"steps where it is known); into a pose visited before: 0.0 %")
    head, rest = failed.split("by one: ")
    shorter = float(rest.split(" %")[0])
    assert head == f"failed runs: 1, {n + 2} steps; shortening the remaining optimum "
    assert shorter <= 100 * (n + 1) / (n + 2) + 0.05 and shorter >= 100 * n / (n + 2) - 0.05
    assert rest.endswith(f"into a pose visited before: {100 * 2 / (n + 2):.1f} %")
