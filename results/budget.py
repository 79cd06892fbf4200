"""How long Table 1 takes on 2 CPU cores as two benchmark lanes, from the recorded wall times.

    python results/budget.py [--table results/table1_before_plugins/table1.json] [--rerun results/table1_rerun/table1.json ...]
                             [--demos results/table1_rerun/demos.txt]

Every row of `results/table1_before_plugins/table1.json` records the wall time of its training and its evaluation, but
many were recorded with three to five jobs sharing the cores. This script:

* takes each row's time from a run made as two benchmark commands side by side on otherwise idle
  cores, 1 thread each: the `--rerun` tables (`results/table1_rerun/`: every maze and KeyCorridor
  command run again), or the row's own record for the rows listed in TWO_LANE (GoToLocal, GoToSeq,
  MultiRoom, recorded with two or three jobs on the cores, and every Adaptformer row, trained and
  evaluated with sub-goal dropout as two lanes);
* only for a row with neither, scales its record down by the 1.4-1.6x that the reruns measured
  between their two-lane times and the records of the same rows (KeyCorridor ~67 -> 41 min), and
  divides a LEAP or LEAP without GC evaluation recorded before the planner scored only changed
  chains and planned steps by the speed-up `perf/planner.py` measured (PLANNER_GAIN);
* adds the generation of each training's demonstrations (`--demos`: the lines `adaptformer demos`
  printed, each ending in its seconds) to the largest command of the config that uses them, the one
  a fresh machine runs first;
* packs each training with its evaluations (one benchmark command) onto two lanes, longest first.

It prints where each command's time came from, the job times and the makespan. Where no row needs
scaling, the job times are all measured and only the packing is computed (the lanes assumed
perfectly packed, one command after another).
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

# rows whose recorded times were taken with two (at times three) jobs on the 2 cores, 1 thread each
TWO_LANE = {("GoToLocalS8N7G2", m) for m in ("adaptformer", "leap", "leap_no_gc")} | {
    ("GoToSeqS5R2", m) for m in ("adaptformer", "leap", "leap_no_gc")} | {
    ("MultiRoomN2S4", m) for m in ("adaptformer", "leap", "leap_no_gc")} | {
    (env, "adaptformer") for env in ("GoToObjMazeS4G2", "GoToObjMazeS4G2Close", "GoToObjMazeS4G1", "KeyCorridorS3R3")}
SCALE = (1.4, 1.6)  # records with more jobs on the cores vs the same rows run as two lanes
# perf/planner.py, this planner vs scoring every copy of every chain (maze checkpoints, 3 epochs)
PLANNER_GAIN = {"leap": 1.55, "leap_no_gc": 1.27, "adaptformer": 1.0}
# `adaptformer demos` prints "<root>/adaptformer/<Env>-<expert>-<episodes>-s<seed>-v0: ..., 123.4 s"
DEMOS_LINE = re.compile(r"/([A-Za-z0-9]+-[a-z]+-\d+-s\d+)-v\d+: .*?([\d.]+) s\s*$")


def read_rows(path: str, what: str) -> list[dict]:
    try:
        return json.loads(Path(path).read_text())["rows"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SystemExit(f"budget: {path} is not a readable Table 1 ({type(e).__name__}: {e}); "
                         f"write it with `adaptformer benchmark --table 1` or pass {what} PATH")


def dataset_of(train_config: str) -> str:
    """The demonstration dataset a row config trains on, named as `adaptformer demos` names it."""
    from omegaconf import OmegaConf

    try:
        data = OmegaConf.load(train_config).data
    except OSError as e:
        raise SystemExit(f"budget: cannot read the row config {train_config} ({type(e).__name__}); "
                         "run from the repository root, where the table's train_config paths point")
    return f"{data.env.split('-')[0]}-{data.get('expert', 'bot')}-{data.get('episodes', 500)}-s{data.get('seed', 0)}"


def read_demos(path: str | None) -> dict[str, float]:
    if not path or not Path(path).exists():
        return {}
    found = {}
    for line in Path(path).read_text().splitlines():
        m = DEMOS_LINE.search(line)
        if m:
            found[m.group(1)] = float(m.group(2))
    return found


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", default="results/table1_before_plugins/table1.json")
    ap.add_argument("--rerun", nargs="*", default=["results/table1_rerun/table1.json"],
                    help="tables of rows run again as two lanes (default results/table1_rerun/table1.json)")
    ap.add_argument("--demos", default="results/table1_rerun/demos.txt",
                    help="what `adaptformer demos` printed for each dataset (default results/table1_rerun/demos.txt)")
    args = ap.parse_args()
    rows = read_rows(args.table, "--table")
    rerun = {}
    for path in args.rerun:
        if Path(path).exists():
            for r in read_rows(path, "--rerun"):
                rerun[(r["env"], r["method"], r["stochastic"])] = r
    demos = read_demos(args.demos)

    def source(r: dict) -> str:
        if (r["env"], r["method"]) in TWO_LANE:
            return "two-lane record"
        return "two-lane rerun" if (r["env"], r["method"], r["stochastic"]) in rerun else "scaled record"

    sources = {kind: [r for r in rows if source(r) == kind]
               for kind in ("two-lane record", "two-lane rerun", "scaled record")}
    scaled = sources["scaled record"]
    print(f"{len(rows)} rows: " + ", ".join(f"{len(rs)} from a {k}" for k, rs in sources.items() if rs))
    if scaled:
        print("scaled: " + ", ".join(f"{r['env']} {r['method']}" + (" stochastic" if r["stochastic"] else "")
                                     for r in scaled))
    datasets = {cfg: dataset_of(cfg) for cfg in {r["train_config"] for r in rows}}
    for scale in SCALE if scaled else (1.0,):
        jobs: dict[str, dict] = {}
        for r in rows:
            kind = source(r)
            if kind == "two-lane record":
                train, ev = r["train_seconds"], r["eval_seconds"]
            elif kind == "two-lane rerun":
                again = rerun[(r["env"], r["method"], r["stochastic"])]
                train, ev = again["train_seconds"], again["eval_seconds"]
            else:
                train = r["train_seconds"] / scale
                ev = r["eval_seconds"] / scale / PLANNER_GAIN[r["method"]]
            name = f"{r['env']} {r['method']}"
            train_key = (r["train_config"], r["overlay"])  # one training serves every row of its config
            job = jobs.setdefault(train_key, {"train": train, "evals": [], "name": name, "demos": 0.0,
                                              "dataset": datasets[r["train_config"]]})
            job["train"] = min(job["train"], train)
            job["evals"].append(ev)
        by_dataset: dict[str, list] = {}
        for job in jobs.values():
            by_dataset.setdefault(job["dataset"], []).append(job)
        for dataset, users in by_dataset.items():
            if dataset in demos:
                max(users, key=lambda j: j["train"] + sum(j["evals"]))["demos"] = demos[dataset]
        sizes = sorted(((j["demos"] + j["train"] + sum(j["evals"])) / 60, j["name"]) for j in jobs.values())[::-1]
        lanes = [0.0, 0.0]
        for minutes, _ in sizes:
            lanes[lanes.index(min(lanes))] += minutes
        train_h = sum(j["train"] for j in jobs.values()) / 3600
        eval_h = sum(sum(j["evals"]) for j in jobs.values()) / 3600
        demos_s = sum(j["demos"] for j in jobs.values())
        head = f"scaling {scale}x: " if scaled else "measured: "
        print(f"{head}{len(jobs)} trainings {train_h:.2f} h, {len(rows)} evaluations {eval_h:.2f} h"
              + (f", demonstrations {demos_s:.0f} s ({len(demos)} datasets)" if demos else
                 ", demonstrations not counted (no --demos file)")
              + f" of job time; two lanes, longest command first: {max(lanes) / 60:.2f} h "
              f"(lanes {lanes[0] / 60:.2f} h and {lanes[1] / 60:.2f} h); largest command: "
              f"{sizes[0][1]} {sizes[0][0]:.0f} min")


if __name__ == "__main__":
    main()
