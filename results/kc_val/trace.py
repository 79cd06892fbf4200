"""Replay the KeyCorridorS3R3 episodes of an `adaptformer test` results.json and say where each run
stopped progressing (run: python results/kc_val/trace.py results/kc_val/arrival).

The recorded actions are replayed on the same map and start (deterministic env), so no model is run.
Per episode: did the agent pick up the key, unlock the locked door, face the ball, face it while
carrying the key (pick up then does nothing: the key must be dropped first), and what it carried at
the end. Prints one line per failed episode and the counts over all episodes.
"""

import collections
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent.parent))
from replay import cells, episodes, start  # noqa: E402


def trace(episode: dict) -> dict:
    env, u = start(episode)
    locked = cells(u, lambda c: c.type == "door" and c.is_locked)
    seen = {"key": None, "unlocked": None, "faced_ball": None, "faced_ball_with_key": None}
    for t, action in enumerate(episode["actions"]):
        ahead = u.grid.get(*u.front_pos)
        carrying = u.carrying.type if u.carrying is not None else None
        if carrying == "key" and seen["key"] is None:
            seen["key"] = t
        if ahead is not None and ahead.type == "ball":
            seen["faced_ball"] = seen["faced_ball"] if seen["faced_ball"] is not None else t
            if carrying == "key" and seen["faced_ball_with_key"] is None:
                seen["faced_ball_with_key"] = t
        env.step(action)
        if seen["unlocked"] is None and any(not u.grid.get(*c).is_locked for c in locked):
            seen["unlocked"] = t
    seen["carrying_at_end"] = u.carrying.type if u.carrying is not None else None
    return seen


def main(folder: str) -> None:
    runs = episodes(folder, "KeyCorridorS3R3")
    counts = collections.Counter()
    for e in runs:
        s = trace(e)
        if not e["success"]:
            counts["failed"] += 1
            for k in ("key", "unlocked", "faced_ball", "faced_ball_with_key"):
                counts[f"failed, {k}"] += s[k] is not None
            counts["failed, key carried at the end"] += s["carrying_at_end"] == "key"
            print(f"seed {e['seed']}: {e['length']} steps, key at {s['key']}, unlocked at {s['unlocked']}, "
                  f"faced the ball at {s['faced_ball']} (with the key at {s['faced_ball_with_key']}), "
                  f"carrying {s['carrying_at_end']} at the end")
    print(f"{len(runs)} episodes; " + ", ".join(f"{k}: {v}" for k, v in counts.items()))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else str(Path(__file__).parent / "arrival"))
