"""Run the whole of Table 1 from scratch as two lanes on 2 CPU cores, and time it.

    python results/table1_lanes.py [--work runs/table1_lanes] [--out results/table1_lanes] [--lanes 2]
                                   [--compare results/table1.json] [--dry-run | --report]

The README's Table 1 commands, one training each (one method of one row config, with the rows that
training serves), run as `--lanes` subprocesses side by side, 1 thread each. When a lane's command
ends it takes the next, longest first (the expected minutes in COMMANDS: the two-lane times that
`results/budget.py` reads). With an empty `--work` every command trains from nothing and generates
its demonstrations on first use (the dataset root is `<work>/data`). Every command shares `--work`,
so the table each one writes to `--out` holds every row finished so far; a final cached command
writes the complete table once all have ended. A rerun with the same `--work` reuses what is
finished (the benchmark's cache), so an interrupted run resumes.

Writes `<out>/table1.{md,json}` (the benchmark's table) and `<out>/lanes.{md,json}`: each command,
its lane, start, end and minutes, the wall time of the whole table, and each row beside the same row
of `--compare` and the paper. `--report` rewrites lanes.md from what is there. Logs: `<work>/logs/`.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

PLANNERS = ["--planners", "paper", "extended"]  # every method with both planners (configs/planners/)
MAZE = ["GoToObjMazeS4G2", "GoToObjMazeS4G2Close", "GoToObjMazeS4G1"]
# (rows, method, flags, expected minutes as one of two lanes: training plus its evaluations; the
# evaluations with the extended planner as recorded, those with the paper's not yet measured)
COMMANDS = [
    (MAZE, "adaptformer", ["--episodes", "50", *PLANNERS], 47),
    (MAZE, "leap", ["--episodes", "50", *PLANNERS], 37),
    (["KeyCorridorS3R3"], "adaptformer", ["--episodes", "50", "--epochs", "10", *PLANNERS], 33),
    (MAZE, "leap_no_gc", ["--episodes", "50", *PLANNERS], 27),
    (["KeyCorridorS3R3"], "leap", ["--episodes", "50", "--epochs", "10", *PLANNERS], 27),
    (["MultiRoomN2S4"], "adaptformer", ["--episodes", "150", "--starts", "1", *PLANNERS], 21),
    (["KeyCorridorS3R3"], "leap_no_gc", ["--episodes", "50", "--epochs", "10", *PLANNERS], 19),
    (["GoToSeqS5R2"], "adaptformer", ["--episodes", "50", "--epochs", "10", *PLANNERS], 15),
    (["GoToSeqS5R2"], "leap", ["--episodes", "50", "--epochs", "10", *PLANNERS], 10),
    (["GoToSeqS5R2"], "leap_no_gc", ["--episodes", "50", "--epochs", "10", *PLANNERS], 8),
    (["GoToLocalS8N7G2"], "adaptformer", ["--episodes", "50", "--epochs", "10", *PLANNERS], 5),
    (["GoToLocalS8N7G2"], "leap", ["--episodes", "50", "--epochs", "10", *PLANNERS], 4),
    (["GoToLocalS8N7G2"], "leap_no_gc", ["--episodes", "50", "--epochs", "10", *PLANNERS], 4),
    (["MultiRoomN2S4"], "leap", ["--episodes", "150", "--starts", "1", *PLANNERS], 3),
    (["MultiRoomN2S4"], "leap_no_gc", ["--episodes", "150", "--starts", "1", *PLANNERS], 2),
]
POLL_S = 5.0  # how often the lanes are checked for a finished command


def command(rows, method, flags, work: Path, out: Path) -> list[str]:
    extra = ["--override", "model.subgoal_dropout=0.5"] if method == "adaptformer" else []
    return ["adaptformer", "benchmark", "--table", "1", "--rows", *rows, "--methods", method, *flags, *extra,
            "--work", str(work), "--out", str(out), "--no-progress"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", default="runs/table1_lanes", help="benchmark work folder (default runs/table1_lanes)")
    ap.add_argument("--out", default="results/table1_lanes", help="tables and lane record (default results/table1_lanes)")
    ap.add_argument("--lanes", type=int, default=2, help="commands run side by side (default 2)")
    ap.add_argument("--dry-run", action="store_true", help="print the commands in lane order, run nothing")
    ap.add_argument("--compare", default="results/table1.json",
                    help="table whose rows lanes.md lists beside this run's (default results/table1.json)")
    ap.add_argument("--report", action="store_true", help="rewrite <out>/lanes.md from <out>/lanes.json and "
                    "<out>/table1.json, run nothing")
    args = ap.parse_args()
    if args.lanes < 1:
        raise SystemExit(f"table1_lanes: --lanes must be >= 1, got {args.lanes}")
    work, out, compare = Path(args.work), Path(args.out), Path(args.compare)
    _rows(compare)  # an unreadable --compare fails now, not after the run
    if args.report:
        try:
            summary = json.loads((out / "lanes.json").read_text())
        except (OSError, ValueError) as e:
            raise SystemExit(f"table1_lanes: cannot read {out / 'lanes.json'} ({type(e).__name__}); "
                             "run the table first (without --report)")
        write_report(out, summary, compare)
        print(f"table1_lanes: wrote {out / 'lanes.md'}")
        return
    queue = sorted(COMMANDS, key=lambda c: -c[3])
    if args.dry_run:
        for rows, method, flags, minutes in queue:
            print(f"~{minutes:>2} min  {shlex.join(command(rows, method, flags, work, out))}")
        print(f"{len(queue)} commands, {sum(c[3] for c in queue)} min of expected job time on {args.lanes} lanes")
        return
    (work / "logs").mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS="1", ADAPTFORMER_DATA=str((work / "data").resolve()))
    running: dict[int, tuple] = {}  # lane -> (Popen, record)
    records: list[dict] = []
    t0 = time.time()

    def start(lane: int) -> None:
        rows, method, flags, minutes = queue.pop(0)
        name = f"{rows[0]} {method}"
        log = work / "logs" / f"{rows[0]}__{method}.log"
        cmd = command(rows, method, flags, work, out)
        rec = {"order": len(COMMANDS) - len(queue), "name": name, "lane": lane, "command": shlex.join(cmd),
               "log": str(log), "expected_min": minutes,
               "start_s": round(time.time() - t0, 1)}
        print(f"[{_clock(time.time() - t0)}] lane {lane}: {name} (~{minutes} min)", flush=True)
        with log.open("w") as fh:  # the child keeps its own handle
            running[lane] = (subprocess.Popen(cmd, env=env, stdout=fh, stderr=subprocess.STDOUT), rec)

    signal.signal(signal.SIGTERM, _interrupt)  # SIGTERM stops the lanes as Ctrl-C does
    try:
        for lane in range(min(args.lanes, len(queue))):
            start(lane)
        while running:
            time.sleep(POLL_S)
            for lane, (proc, rec) in list(running.items()):
                if proc.poll() is None:
                    continue
                rec.update(end_s=round(time.time() - t0, 1), rc=proc.returncode)
                rec["minutes"] = round((rec["end_s"] - rec["start_s"]) / 60, 1)
                records.append(rec)
                del running[lane]
                status = "done" if proc.returncode == 0 else f"FAILED (exit {proc.returncode}, see {rec['log']})"
                print(f"[{_clock(time.time() - t0)}] lane {lane}: {rec['name']} {status} in {rec['minutes']} min",
                      flush=True)
                if queue:
                    start(lane)
    except KeyboardInterrupt:
        for proc, _ in running.values():
            proc.terminate()
        for proc, _ in running.values():
            proc.wait()
        raise SystemExit("table1_lanes: interrupted; rerun the same command to resume from what is finished")
    wall = time.time() - t0
    failed = [r for r in records if r["rc"] != 0]
    if not failed:  # every row is cached under work now: one cached command writes the whole table
        rows, method, flags, _ = COMMANDS[-1]
        subprocess.run(command(rows, method, flags, work, out), env=env, check=True, stdout=subprocess.DEVNULL)
    summary = {"wall_seconds": round(wall), "lanes": args.lanes, "argv": sys.argv[1:],
               "commands": sorted(records, key=lambda r: r["order"])}
    (out / "lanes.json").write_text(json.dumps(summary, indent=1) + "\n")
    write_report(out, summary, compare)
    print(f"table1_lanes: {len(records)} commands in {wall / 3600:.2f} h; {out}/table1.md, {out}/lanes.md")
    if failed:
        raise SystemExit(f"table1_lanes: {len(failed)} command(s) failed: " + ", ".join(r["name"] for r in failed))


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _rows(path: Path) -> dict:
    """The rows of a Table 1 json by (env, method, stochastic, planner); {} where the file is missing."""
    if not path.exists():
        return {}
    try:
        return {(r["env"], r["method"], r["stochastic"], r.get("planner", "config")): r
                for r in json.loads(path.read_text())["rows"]}
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SystemExit(f"table1_lanes: {path} is not a readable Table 1 ({type(e).__name__}: {e}); "
                         "restore it (git checkout -- results/table1.json) or pass another --compare") from None


def write_report(out: Path, summary: dict, compare: Path) -> None:
    """lanes.md: the wall time, each command's lane and minutes, and each row of this run beside the
    same row of `compare` and the paper's number."""
    records, lanes = summary["commands"], summary["lanes"]
    wall = summary["wall_seconds"]
    lines = [f"# Table 1 as {lanes} lanes: {wall / 3600:.2f} h wall time", "",
             f"`{shlex.join(['python', 'results/table1_lanes.py', *summary.get('argv', [])])}`: every command 1 thread, "
             "trained from nothing, demonstrations generated on first use.", "",
             "| lane | command | start | end | minutes | expected |", "|---|---|---|---|---|---|"]
    for r in records:
        lines.append(f"| {r['lane']} | {r['name']}{'' if r['rc'] == 0 else ' (failed)'} | {_clock(r['start_s'])} | "
                     f"{_clock(r['end_s'])} | {r['minutes']} | {r['expected_min']} |")
    per_lane: dict[int, float] = {}
    for r in records:
        per_lane[r["lane"]] = per_lane.get(r["lane"], 0.0) + r["minutes"]
    lines += ["", "Busy minutes per lane: " + ", ".join(f"lane {k} {v:.0f}" for k, v in sorted(per_lane.items()))]
    ours, ref = _rows(out / "table1.json"), _rows(compare)
    def pct(v):
        return "—" if v is None else f"{100 * v:.1f}"

    if ours:
        lines += ["", f"Success (%) of this run beside `{compare}` and the paper:", "",
                  "| env | setting | method | planner | this run | SPL | stall | " + f"{compare.name} | paper | "
                  "train min | eval min |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        for key, r in ours.items():
            before = ref.get(key)
            lines.append(
                f"| {r['env']} | {'stochastic' if r['stochastic'] else 'deterministic'} | {r['method']} | "
                f"{r.get('planner', 'config')} | "
                f"{pct(r['success_mean'])} ± {100 * r['success_std']:.0f} | {r.get('spl', 0):.2f} | "
                f"{r.get('stall_rate', 0):.2f} | {pct(before and before['success_mean'])} | {pct(r.get('paper'))} | "
                f"{r['train_seconds'] / 60:.1f} | {r['eval_seconds'] / 60:.1f} |")
    (out / "lanes.md").write_text("\n".join(lines) + "\n")


def _clock(seconds: float) -> str:
    s = int(seconds)
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


if __name__ == "__main__":
    main()
