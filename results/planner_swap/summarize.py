"""LEAP's checkpoints planned with Adaptformer's planner, beside both methods with their own planners.

    python results/planner_swap/summarize.py      # writes results/planner_swap/table.md

Reads the evaluations in this folder (each `results.json` / `table1.json` holds its command) and the
Table 1 rows of `results/table1_before_plugins/table1.json` (Table 1; its LEAP rows) and `results/table1_rerun/table1.json`
(the second run, whose LEAP checkpoints are the ones tested here for the maze and KeyCorridor). The
Adaptformer rows compared are those of the paper's method, trained before sub-goal dropout was the
default: `results/subgoal/paper_method/table1.json` (Table 1's rows then) and the second run.
"""

from __future__ import annotations

import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
PAPER_METHOD = ROOT / "results" / "subgoal" / "paper_method" / "table1.json"  # Table 1's Adaptformer rows before
ROWS = ("GoToLocalS8N7G2", "GoToObjMazeS4G2", "GoToObjMazeS4G2Close", "GoToObjMazeS4G1", "GoToSeqS5R2", "KeyCorridorS3R3",
        "MultiRoomN2S4")


def rows_of(path: Path) -> dict:
    """(env, method, stochastic) -> row of a table1.json ({} where there is none)."""
    if not path.exists():
        return {}
    return {(r["env"], r["method"], bool(r["stochastic"])): r for r in json.loads(path.read_text())["rows"]}


def table_rows(path: Path) -> dict:
    """(env, method) -> deterministic row of a table1.json."""
    return {(env, method): r for (env, method, stochastic), r in rows_of(path).items() if not stochastic}


def write_table(lines: list[str], path: Path) -> None:
    """Print the markdown lines and write them to path."""
    text = "\n".join(lines) + "\n"
    print(text, end="")
    path.write_text(text)


def summary(path: Path | None, env: str) -> dict | None:
    """The env's summary in an `adaptformer test` results.json, or None where there is no such file."""
    if path is None or not path.exists():
        return None
    return json.loads(path.read_text())["summaries"][env]


def first_maps_success(path: Path, env: str, n_maps: int = 20) -> float:
    """Success % over the episodes of the first n_maps map seeds of a results.json."""
    eps = json.loads(path.read_text())["episodes"][env]
    seeds = set(sorted({e["seed"] for e in eps})[:n_maps])
    kept = [e for e in eps if e["seed"] in seeds]
    return 100 * sum(e["success"] for e in kept) / len(kept)


def swapped(env: str) -> tuple[float, int] | None:
    """Success % and episodes of LEAP's checkpoint with Adaptformer's planner on the test row."""
    for path in (HERE / env / "results.json", HERE / env / "af_planner_test" / "results.json"):
        s = summary(path, env)
        if s is not None:
            return 100 * s["success_mean"], s["episodes"]
    r = table_rows(HERE / env / "table1.json").get((env, "leap"))
    return (100 * r["success_mean"], r["episodes"]) if r is not None else None


def cell(rows: dict, env: str, method: str) -> str:
    r = rows.get((env, method))
    return f"{100 * r['success_mean']:.1f}" if r else "-"


def main() -> int:
    table, rerun = table_rows(ROOT / "results/table1_before_plugins/table1.json"), table_rows(ROOT / "results/table1_rerun/table1.json")
    table.update(table_rows(PAPER_METHOD))  # Adaptformer: the paper's method, as the LEAP checkpoints were compared with
    lines = ["# LEAP planned with Adaptformer's planner (test rows, success %)", "",
             "| row | LEAP, Adaptformer's planner | episodes | LEAP, own planner (second run / Table 1) | "
             "Adaptformer without sub-goal dropout, own planner (second run / Table 1 then) |", "|---|---|---|---|---|"]
    for env in ROWS:
        got = swapped(env)
        if got is None:
            continue
        # the second run's MultiRoom row is of an earlier config (300 epochs), and it has no LEAP there
        again = {} if env == "MultiRoomN2S4" else rerun
        lines.append(f"| {env} | {got[0]:.1f} | {got[1]} | {cell(again, env, 'leap')} / {cell(table, env, 'leap')} | "
                     f"{cell(again, env, 'adaptformer')} / {cell(table, env, 'adaptformer')} |")
    mr, leap_row = HERE / "MultiRoomN2S4", ROOT / "results/multiroom_seeds/leap_row_planner"
    # planner: (validation results.json, test results.json)
    runs = [("LEAP's own planner (argmax, horizon open loop) + Table 1's Adaptformer flags, 16 chains",
             leap_row / "val/results.json", leap_row / "test/results.json"),
            ("Adaptformer's whole planner (sampled, first action executed) + the flags, 16 chains",
             mr / "af_planner_val/results.json", mr / "af_planner_test/results.json"),
            ("LEAP's own planner + warm_start, 16 chains", mr / "warm_start_val/results.json", None),
            ("LEAP's own planner + explore_noops, noop_scope=local, 16 chains",
             mr / "explore_noops_val/results.json", None)]

    def success(path):
        got = summary(path, "MultiRoomN2S4")
        return "-" if got is None else f"{100 * got['success_mean']:.1f}"

    found = [(name, success(v), success(t)) for name, v, t in runs if v.exists()]
    if found:
        lines += ["", "MultiRoomN2S4, LEAP's checkpoint (Table 1's LEAP training):", "",
                  "| planner | validation % (60 runs) | test % (150 runs) |", "|---|---|---|"]
        lines += [f"| {name} | {v} | {t} |" for name, v, t in found]
    af = HERE / "adaptformer_G2"
    goals = [(name, af / sub / "results.json") for name, sub in
             (("its own goal proposals (Table 1's setting)", "own_goals"),
              ("the oracle goal (nearest remaining goal, no sub-goal)", "oracle_goal"))]
    goals = [(name, summary(p, "GoToObjMazeS4G2")) for name, p in goals if p.exists()]
    if goals:
        lines += ["", "GoToObjMazeS4G2, Adaptformer's maze checkpoint (the maze command retrained, best epoch 10) "
                  "with its own planner and:", "", "| goals | success % (250 episodes) |", "|---|---|"]
        lines += [f"| {name} | {100 * s['success_mean']:.1f} |" for name, s in goals]
    # variants of the Adaptformer model, trained like the row, on the first 20 G2 maps (100 episodes)
    variants = [(name, af / sub / "table1.json") for name, sub in
                (("`--override model.policy_head=categorical`", "categorical"),
                 ("`--override model.use_subgoal=false`, planned with the augmentation's sub-goal token "
                  "(before the planner dropped it for such a model)", "no_subgoal"),
                 ("`--override model.use_subgoal=false`, planned without a sub-goal, as trained",
                  "no_subgoal_fixed"))]
    variants = [(name, table_rows(p).get(("GoToObjMazeS4G2", "adaptformer"))) for name, p in variants if p.exists()]
    if any(r for _, r in variants):
        first20 = {"Adaptformer (the retrained maze checkpoint above)":
                   first_maps_success(af / "own_goals/results.json", "GoToObjMazeS4G2"),
                   "LEAP, Adaptformer's planner": first_maps_success(HERE / "GoToObjMazeS4G2/results.json",
                                                                     "GoToObjMazeS4G2")}
        lines += ["", "GoToObjMazeS4G2, the first 20 maps (100 episodes), Adaptformer's planner:", "",
                  "| model | success % |", "|---|---|"]
        lines += [f"| {name} | {v:.1f} |" for name, v in first20.items()]
        lines += [f"| Adaptformer trained with {name} | {100 * r['success_mean']:.1f} |" for name, r in variants if r]
    write_table(lines, HERE / "table.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
