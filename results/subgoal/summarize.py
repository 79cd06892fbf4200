"""Adaptformer trained without the sub-goal token or with sub-goal dropout, beside Table 1 and LEAP.

    python results/subgoal/summarize.py      # writes results/subgoal/table.md

Reads the `table1.json` files under each variant folder here (`no_subgoal/<row>/`, `dropout/<row>/`,
`dropout_seed1/maze/`, `dropout_seed<S>/MultiRoomN2S4/`,
written by the benchmark commands in README.md, each row holding its own command),
`paper_method/table1.json` (Table 1's Adaptformer rows before sub-goal dropout became the default,
the paper's method), `results/table1_before_plugins/table1.json` (its LEAP rows) and the LEAP-with-Adaptformer's-planner
rows of `results/planner_swap/`.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT / "results" / "planner_swap"))
from summarize import PAPER_METHOD, ROWS, rows_of, summary, write_table  # noqa: E402  (results/planner_swap/summarize.py)

NOISY = ("GoToObjMazeS4G2", "GoToLocalS8N7G2")
VARIANTS = (("no_subgoal", "without sub-goal (`model.use_subgoal=false`)"),
            ("dropout", "sub-goal dropout 0.5 (`model.subgoal_dropout=0.5`)"),
            ("dropout_seed1", "sub-goal dropout 0.5, training seed 1 (`seed_everything=1`)"),
            ("dropout_seed2", "sub-goal dropout 0.5, training seed 2 (`seed_everything=2`)"))


def leap_swapped(env: str, stochastic: bool) -> float | None:
    """LEAP's checkpoint with Adaptformer's planner (results/planner_swap), success %."""
    swap = ROOT / "results" / "planner_swap" / env
    if not stochastic:
        for path in (swap / "results.json", swap / "af_planner_test" / "results.json"):
            s = summary(path, env)
            if s is not None:
                return 100 * s["success_mean"]
    r = rows_of(swap / "table1.json").get((env, "leap", stochastic))
    return None if r is None else 100 * r["success_mean"]


def pct(r) -> str:
    return "-" if r is None else f"{100 * r['success_mean']:.1f}"


def main() -> int:
    table = rows_of(ROOT / "results" / "table1_before_plugins" / "table1.json")
    table.update(rows_of(PAPER_METHOD))  # Adaptformer: the paper's method (Table 1 before the dropout default)
    variants = {}
    for name, _ in VARIANTS:
        variants[name] = {}
        for f in sorted((HERE / name).glob("*/table1.json")):
            variants[name].update(rows_of(f))
    heads = " | ".join(label for _, label in VARIANTS)
    lines = ["# Adaptformer's sub-goal token: hidden, or dropped from half the training windows", "",
             "Written by `python results/subgoal/summarize.py`. Success %, each with the planner named; the "
             "Adaptformer variants with Table 1's protocol, planner flags and episodes; stall rates in brackets.", "",
             f"| row | setting | Adaptformer, paper's method (Table 1 then) | {heads} | LEAP, own planner (Table 1) | "
             "LEAP, Adaptformer's planner | paper Adaptformer | episodes |",
             "|---|---|---|" + "---|" * len(VARIANTS) + "---|---|---|---|"]

    def cell(r) -> str:
        return "-" if r is None else f"{100 * r['success_mean']:.1f} ({r['stall_rate']:.2f})"

    for stochastic in (False, True):
        for env in ROWS:
            if stochastic and env not in NOISY:
                continue
            key = (env, "adaptformer", stochastic)
            got = [variants[name].get(key) for name, _ in VARIANTS]
            if not any(got):
                continue
            t1 = table.get(key)
            swap = leap_swapped(env, stochastic)
            paper = "-" if t1 is None or t1.get("paper") is None else f"{100 * t1['paper']:.0f}"
            episodes = next(r["episodes"] for r in got if r)
            lines.append(f"| {env} | {'stochastic 0.2' if stochastic else 'deterministic'} | {cell(t1)} | "
                         + " | ".join(cell(r) for r in got)
                         + f" | {pct(table.get((env, 'leap', stochastic)))} | "
                         f"{'-' if swap is None else f'{swap:.1f}'} | {paper} | {episodes} |")
    lines += ["", "Commands, with the wall minutes of the row's training (shared by the rows of its config) and "
              "of its evaluation, each run as one of two 1-thread lanes on 2 cores:", ""]
    for name, _ in VARIANTS:
        for r in variants[name].values():
            lines.append(f"- {name}, {r['env']}{' stochastic' if r['stochastic'] else ''}: `{r['command']}` "
                         f"(train {r['train_seconds'] / 60:.0f} min, eval {r['eval_seconds'] / 60:.1f} min)")
    write_table(lines, HERE / "table.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
