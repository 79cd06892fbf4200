"""Estimate how long Table 1 takes on 2 CPU cores as two benchmark lanes, from the recorded wall times.

    python results/budget.py [--table results/table1.json] [--rerun results/table1_rerun/table1.json]

Every row of `results/table1.json` records the wall time of its training and its evaluation, but
they were recorded with two to five jobs sharing the cores. This script:

* takes the two-lane measurements where there are some (`--rerun`: the Adaptformer maze and
  KeyCorridor rows run again as two benchmark commands side by side; and the rows listed in
  TWO_LANE, recorded with two or three jobs on the cores);
* scales every other recorded time down by the 1.4-1.6x that the rerun measured between its
  two-lane times and the records of the same rows (KeyCorridor ~67 -> 41 min, MultiRoom 24.7 ->
  17.4 min);
* divides LEAP and LEAP without GC evaluations recorded before the planner scored only changed
  chains and planned steps by the speed-up `benchmarks/planner.py` measured for them (PLANNER_GAIN);
* packs each training with its evaluations (one benchmark command) onto two lanes, longest first.

It prints the job times and the makespan for the low and the high scaling. An estimate, not a
measurement: the lanes are assumed perfectly packed and the scaling uniform.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

# rows whose recorded times were taken with two (at times three) jobs on the 2 cores, 1 thread each
TWO_LANE = {("GoToLocalS8N7G2", m) for m in ("adaptformer", "leap", "leap_no_gc")} | {
    ("GoToSeqS5R2", m) for m in ("adaptformer", "leap", "leap_no_gc")} | {
    ("MultiRoomN2S4", m) for m in ("adaptformer", "leap", "leap_no_gc")}
SCALE = (1.4, 1.6)  # records with more jobs on the cores vs the same rows run as two lanes
# benchmarks/planner.py, this planner vs scoring every copy of every chain (maze checkpoints, 3 epochs)
PLANNER_GAIN = {"leap": 1.55, "leap_no_gc": 1.27, "adaptformer": 1.0}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", default="results/table1.json")
    ap.add_argument("--rerun", default="results/table1_rerun/table1.json")
    args = ap.parse_args()
    try:
        rows = json.loads(Path(args.table).read_text())["rows"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SystemExit(f"budget: {args.table} is not a readable Table 1 ({type(e).__name__}: {e}); "
                         "write it with `adaptformer benchmark --table 1` or pass --table PATH")
    rerun = {}
    if Path(args.rerun).exists():
        for r in json.loads(Path(args.rerun).read_text())["rows"]:
            rerun[(r["env"], r["method"], r["stochastic"])] = r
    for scale in SCALE:
        jobs: dict[str, dict] = {}
        for r in rows:
            key = (r["env"], r["method"], r["stochastic"])
            train_dir = r["checkpoint"].split("/checkpoints")[0]
            measured = (r["env"], r["method"]) in TWO_LANE
            again = rerun.get(key)
            if measured:
                train, ev = r["train_seconds"], r["eval_seconds"]
            elif again is not None:
                train, ev = again["train_seconds"], again["eval_seconds"]
            else:
                train = r["train_seconds"] / scale
                ev = r["eval_seconds"] / scale / PLANNER_GAIN[r["method"]]
            job = jobs.setdefault(train_dir, {"train": train, "evals": [], "name": f"{r['env']} {r['method']}"})
            job["train"] = min(job["train"], train)  # one training serves every row of its config
            job["evals"].append(ev)
        sizes = sorted(((j["train"] + sum(j["evals"])) / 60, j["name"]) for j in jobs.values())[::-1]
        lanes = [0.0, 0.0]
        for minutes, _ in sizes:
            lanes[lanes.index(min(lanes))] += minutes
        train_h = sum(j["train"] for j in jobs.values()) / 3600
        eval_h = sum(sum(j["evals"]) for j in jobs.values()) / 3600
        print(f"scaling {scale}x: {len(jobs)} trainings {train_h:.2f} h, {len(rows)} evaluations {eval_h:.2f} h of "
              f"job time; two lanes, longest command first: {max(lanes) / 60:.2f} h "
              f"(lanes {lanes[0] / 60:.2f} h and {lanes[1] / 60:.2f} h); largest command: "
              f"{sizes[0][1]} {sizes[0][0]:.0f} min")


if __name__ == "__main__":
    main()
