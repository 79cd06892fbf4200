"""Replay the MultiRoomN2S4 episodes of an `adaptformer test` (or benchmark) results.json and say where
the failed runs stopped: did the agent face the closed door, try forward into it, open it, pass it.

    python results/turns_last_val/multiroom_trace.py runs/benchmark/eval/1/MultiRoomN2S4__adaptformer__det

The recorded actions are replayed on the same map and start (deterministic env), so no model is run.
Prints the counts over the failed runs, then one line per run that faced the closed door and never
opened it, with the actions taken while facing it (0 left, 1 right, 2 forward, 3 pick up, 4 drop,
5 toggle).
"""

import collections
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent.parent))
from replay import cells, episodes, start  # noqa: E402


def trace(episode: dict) -> dict:
    env, u = start(episode)
    doors = cells(u, lambda c: c.type == "door")
    at_door, opened, passed = [], None, None
    for t, action in enumerate(episode["actions"]):
        front = tuple(int(v) for v in u.front_pos)
        if front in doors and not u.grid.get(*front).is_open:
            at_door.append(int(action))
        env.step(action)
        if opened is None and any(u.grid.get(*d).is_open for d in doors):
            opened = t
        if passed is None and (int(u.agent_pos[0]), int(u.agent_pos[1])) in doors:
            passed = t
    return {"at_door": at_door, "opened": opened, "passed": passed}


def main(folder: str) -> None:
    runs = episodes(folder, "MultiRoomN2S4")
    counts, lines = collections.Counter(), []
    for e in runs:
        if e["success"]:
            continue
        s = trace(e)
        counts["failed"] += 1
        counts["faced the closed door"] += bool(s["at_door"])
        counts["opened it"] += s["opened"] is not None
        counts["passed the doorway"] += s["passed"] is not None
        if s["at_door"] and s["opened"] is None:
            counts["faced it, never opened"] += 1
            counts["... and never tried forward into it"] += 2 not in s["at_door"]
            lines.append(f"seed {e['seed']}: actions facing the closed door {s['at_door']}")
    print(f"{len(runs)} runs; " + ", ".join(f"{k}: {v}" for k, v in counts.items()))
    print("\n".join(lines))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/benchmark/eval/1/MultiRoomN2S4__adaptformer__det")
