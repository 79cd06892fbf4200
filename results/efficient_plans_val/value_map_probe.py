"""Does a trained model.value_iteration map rank cells by their distance to the target?

For the first validation maps of an env (start 0), the learned value map toward the mission's first
remaining goal cell is compared with minus the BFS distance to that cell over the free cells (doors
count as free): the Spearman rank correlation per map, then its mean, min and max. An exact value
iteration gives 1.0 (tests/test_model.py sets its weights).

    python results/efficient_plans_val/value_map_probe.py --ckpt CKPT [--env GoToObjMazeS4G2] [--maps 20]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import numpy as np
import torch


def ranks(a: np.ndarray) -> np.ndarray:
    return a.argsort(kind="stable").argsort(kind="stable").astype(float)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ckpt", required=True)
    ap.add_argument("--env", default="GoToObjMazeS4G2")
    ap.add_argument("--maps", type=int, default=20)
    args = ap.parse_args()
    torch.set_num_threads(1)
    from adaptformer.envs import make_env, reset_with_start
    from adaptformer.envs.cells import cell_distances
    from adaptformer.envs.state import remaining_goals
    from adaptformer.evaluation.protocol import VAL_SEED_BASE
    from adaptformer.training.checkpoint import load_module

    model = load_module(args.ckpt).eval().model
    if getattr(model, "value_iteration", None) is None:
        raise SystemExit(f"{args.ckpt}: trained without model.value_iteration; nothing to probe")
    cors = []
    for seed in range(VAL_SEED_BASE, VAL_SEED_BASE + args.maps):
        env = make_env(args.env)
        with contextlib.redirect_stdout(io.StringIO()):
            reset_with_start(env, seed, 0)
        u = env.unwrapped
        target = tuple(int(v) for v in remaining_goals(env)[0])
        W, H = u.grid.width, u.grid.height
        free = np.array([[(c := u.grid.get(x, y)) is None or c.type == "door" for y in range(H)] for x in range(W)])
        dist = cell_distances(free, target)
        grid = torch.as_tensor(u.grid.encode(), dtype=torch.long)[None]
        with torch.no_grad():
            v = model.value_iteration(model.grid_encoder.embed(grid), torch.tensor([target]))[0].numpy()
        cells = [c for c in dist if c != target]
        cors.append(np.corrcoef(ranks(np.array([v[c] for c in cells])), ranks(np.array([-dist[c] for c in cells])))[0, 1])
        env.close()
    print(f"{args.env}, {len(cors)} validation maps: Spearman(v, -BFS distance to the first goal) over the free "
          f"cells: mean {np.mean(cors):.3f}, min {np.min(cors):.3f}, max {np.max(cors):.3f}")


if __name__ == "__main__":
    main()
