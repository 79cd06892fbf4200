"""results/table1_lanes.py: its commands are the README's Table 1 commands, and its lanes schedule,
record and report them (the benchmark replaced by short stand-in commands)."""

from __future__ import annotations

import importlib.util
import json
import re
import shlex
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def lanes():
    spec = importlib.util.spec_from_file_location("table1_lanes", REPO / "results" / "table1_lanes.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def readme_commands() -> set[tuple]:
    """(rows, method, flags) of every `adaptformer benchmark` command in the README's Table 1 block,
    one per method (the --override that names the sub-goal dropout default is the script's own)."""
    text = (REPO / "README.md").read_text()
    table1 = text[text.index("### Table 1"):]
    block = re.search(r"```bash\n(.*?)```", table1, re.S).group(1).splitlines()
    found = set()
    for line in block:
        if not line.startswith("adaptformer benchmark"):
            continue
        words = shlex.split(line.split("#")[0].replace("$A", ""))[2:]
        rows = tuple(words[words.index("--rows") + 1: words.index("--methods")])
        methods, flags = [], []
        i = words.index("--methods") + 1
        while i < len(words) and not words[i].startswith("--"):
            methods.append(words[i])
            i += 1
        flags = words[i:]
        found |= {(rows, m, tuple(flags)) for m in methods}
    return found


def test_the_commands_are_the_readmes(lanes):
    ours = {(tuple(rows), method, tuple(flags)) for rows, method, flags, _ in lanes.COMMANDS}
    assert ours == readme_commands()
    assert len(ours) == 15  # 5 row configs x 3 methods: one training each


def test_lanes_run_every_command_longest_first_and_report(lanes, monkeypatch, tmp_path):
    ran = tmp_path / "ran"
    ran.mkdir()

    def command(rows, method, flags, work, out):
        name = f"{rows[0]}__{method}"
        fail = "sys.exit(3)" if name == "GoToSeqS5R2__leap" else ""
        return [sys.executable, "-c", f"import sys, time, pathlib; time.sleep(0.1); "
                f"pathlib.Path({str(ran / name)!r}).touch(); {fail}"]

    monkeypatch.setattr(lanes, "command", command)
    monkeypatch.setattr(lanes, "POLL_S", 0.02)
    out, work = tmp_path / "out", tmp_path / "work"
    monkeypatch.setattr(sys, "argv", ["table1_lanes.py", "--work", str(work), "--out", str(out)])
    with pytest.raises(SystemExit, match="1 command\\(s\\) failed: GoToSeqS5R2 leap"):
        lanes.main()
    summary = json.loads((out / "lanes.json").read_text())
    records = summary["commands"]
    assert len(records) == 15 and len(list(ran.iterdir())) == 15
    assert {r["lane"] for r in records} == {0, 1}
    assert [r["rc"] != 0 for r in records].count(True) == 1
    assert [r["order"] for r in records] == list(range(1, 16))  # in the order they started
    expected = [r["expected_min"] for r in records]  # longest first
    assert expected == sorted(expected, reverse=True)
    for lane in (0, 1):  # a lane runs one command at a time
        mine = [r for r in records if r["lane"] == lane]
        assert all(a["end_s"] <= b["start_s"] for a, b in zip(mine, mine[1:]))
    md = (out / "lanes.md").read_text()
    assert "GoToSeqS5R2 leap (failed)" in md and "Busy minutes per lane" in md

    (out / "table1.json").write_text(json.dumps({"rows": [{
        "env": "GoToObjMazeS4G2", "method": "adaptformer", "stochastic": False, "success_mean": 0.9,
        "success_std": 0.2, "paper": 0.53, "spl": 0.4, "stall_rate": 0.3, "train_seconds": 600,
        "eval_seconds": 60}]}))
    monkeypatch.setattr(sys, "argv", ["table1_lanes.py", "--out", str(out), "--report",
                                      "--compare", str(REPO / "results" / "table1_before_plugins" / "table1.json")])
    lanes.main()
    md = (out / "lanes.md").read_text()
    assert "| GoToObjMazeS4G2 | deterministic | adaptformer | config | 90.0 ± 20 | 0.40 | 0.30 | 86.0 | 53.0 | 10.0 | 1.0 |" in md


def test_report_without_a_run_says_what_to_do(lanes, monkeypatch, tmp_path):
    monkeypatch.setattr(sys, "argv", ["table1_lanes.py", "--out", str(tmp_path), "--report"])
    with pytest.raises(SystemExit, match="cannot read .*lanes.json .*run the table first"):
        lanes.main()


def test_an_unreadable_compare_table_fails_before_anything_runs(lanes, monkeypatch, tmp_path):
    bad = tmp_path / "table1.json"
    bad.write_text("{not json")
    monkeypatch.setattr(lanes, "command", lambda *a: pytest.fail("nothing may run"))
    monkeypatch.setattr(sys, "argv", ["table1_lanes.py", "--work", str(tmp_path / "work"), "--out",
                                      str(tmp_path / "out"), "--compare", str(bad)])
    with pytest.raises(SystemExit, match="is not a readable Table 1 .*pass another --compare"):
        lanes.main()
    assert not (tmp_path / "work").exists() and not (tmp_path / "out").exists()
