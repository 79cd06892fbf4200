"""MultiRoomN2S4, Adaptformer: success over several trainings (training seeds), Table 1's settings.

    python results/multiroom_seeds/summarize.py      # prints the table, writes summary.md beside it

Reads the MultiRoom Adaptformer row of results/table1.json (seed 0), results/table1_rerun/table1.json
(seed 0 again, another run) and results/multiroom_seeds/seed*/table1.json (the seeds of this folder).
Then replays each seed's evaluation runs (seed*/episodes.json, the evaluation's per-run results) to
say where the failed runs stopped: the door (closed; the agent faced it or never did), the door
opened but never passed, or the second room reached without the goal within the 40 steps.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def row(path: Path) -> dict | None:
    rows = json.loads(path.read_text())["rows"]
    for r in rows:
        if r["env"] == "MultiRoomN2S4" and r["method"] == "adaptformer" and not r["stochastic"]:
            return r
    return None


def stages(path: Path) -> dict:
    """Counts of success / failure stage over the runs of one evaluation, from replaying its actions."""
    from minigrid.core.world_object import Door

    from adaptformer.envs import make_env, reset_with_start

    out: dict[str, int] = {}
    for e in json.loads(path.read_text())["episodes"]["MultiRoomN2S4"]:
        env = make_env("MultiRoomN2S4")
        reset_with_start(env, e["seed"], e["start_index"])
        u = env.unwrapped
        doors = [(i, j) for i in range(u.width) for j in range(u.height) if isinstance(u.grid.get(i, j), Door)]

        def room(p):
            for k, r in enumerate(u.rooms):
                (x, y), (w, h) = r.top, r.size
                if x < p[0] < x + w - 1 and y < p[1] < y + h - 1:
                    return k
            return None

        first, opened, through, faced = room(u.agent_pos), False, False, False
        for a in e["actions"]:
            faced |= isinstance(u.grid.get(*u.front_pos), Door)
            env.step(a)
            opened |= any(u.grid.get(*d).is_open for d in doors)
            here = room(u.agent_pos)
            through |= here is not None and here != first
        env.close()
        if e["success"]:
            key = "success"
        elif through:
            key = "failed: in the second room, goal not reached"
        elif opened:
            key = "failed: door opened, never passed"
        else:
            key = "failed: door closed, " + ("faced" if faced else "never faced")
        out[key] = out.get(key, 0) + 1
    return out


def main() -> int:
    sources = [("0 (Table 1)", ROOT / "results/table1.json"), ("0 (second run)", ROOT / "results/table1_rerun/table1.json")]
    # seed0/ is seed 0 trained a third time, with 1 thread as the second run: the same training
    # again (same success), listed but not counted twice in the mean
    sources += [(p.parent.name.removeprefix("seed") + (" (third run)" if p.parent.name == "seed0" else ""), p)
                for p in sorted(HERE.glob("seed*/table1.json"))]
    lines = ["| training seed | success % (150 runs) | stall rate | train s | eval s | checkpoint |", "|---|---|---|---|---|---|"]
    values = []
    for name, path in sources:
        r = row(path)
        if r is None:
            continue
        if "third run" not in name:
            values.append(100 * r["success_mean"])
        lines.append(f"| {name} | {100 * r['success_mean']:.1f} | {r.get('stall_rate', float('nan')):.2f} | "
                     f"{r['train_seconds']:.0f} | {r['eval_seconds']:.0f} | {r['checkpoint_kind']} |")
    mean = statistics.mean(values)
    sd = statistics.stdev(values) if len(values) > 1 else 0.0
    lines.append("")
    lines.append(f"{len(values)} trainings (the third seed-0 run not counted): mean {mean:.1f} %, standard deviation {sd:.1f} points, "
                 f"standard error of the mean {sd / len(values) ** 0.5:.1f} (paper 71 %)")
    keys = ["success", "failed: door closed, never faced", "failed: door closed, faced",
            "failed: door opened, never passed", "failed: in the second room, goal not reached"]
    runs = [(p.parent.name.removeprefix("seed"), stages(p)) for p in sorted(HERE.glob("seed*/episodes.json"))]
    if runs:
        lines += ["", "Where the 150 runs ended (replayed from each evaluation's actions):", "",
                  "| training seed | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
        lines += [f"| {name} | " + " | ".join(str(c.get(k, 0)) for k in keys) + " |" for name, c in runs]
    text = "\n".join(lines) + "\n"
    print(text, end="")
    (HERE / "summary.md").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
