"""Does a model.value_iteration map rank cells by their distance to the target?

For the first validation maps of an env (start 0), the value map toward the mission's first
remaining goal cell is compared with minus the BFS distance to that cell over the free cells (doors
count as free): the Spearman rank correlation per map, then its mean, min and max. An exact value
iteration gives 1.0 (tests/test_model.py sets its weights).

Two sources of the map:

    # a trained checkpoint's own value map
    python results/efficient_plans_val/value_map_probe.py --ckpt CKPT [--env GoToObjMazeS4G2] [--maps 20]
    # can a value module learn distances from the demonstrations' steps to go at all? A fresh model
    # (configs/maze.yaml's sizes), only its cell embeddings and value module trained, on the loss of
    # model.value_supervision alone, for --fit-steps batches of the GoToObjMazeS4 demonstrations
    python results/efficient_plans_val/value_map_probe.py --fit-steps 400
    # (the value iteration network, --kind vin, and --moves, model.value_move_supervision, are retired:
    # docs/retired.md; their runs read with the commit named there)
    # where the map is right, does the policy follow it? (a saved run of the same checkpoint)
    python results/efficient_plans_val/value_map_probe.py --ckpt CKPT --crosstab RESULTS [--episodes 40]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import time

import numpy as np
import torch


def ranks(a: np.ndarray) -> np.ndarray:
    return a.argsort(kind="stable").argsort(kind="stable").astype(float)


def free_map(u) -> np.ndarray:
    """(W, H) bool: the cells the distances run over (empty cells and doors) of an unwrapped env."""
    return np.array([[(c := u.grid.get(x, y)) is None or c.type == "door" for y in range(u.grid.height)]
                     for x in range(u.grid.width)])


def value_map(model, u, target: tuple) -> np.ndarray:
    """The model's value map (W, H) toward target on the env's current grid."""
    grid = torch.as_tensor(u.grid.encode(), dtype=torch.long)[None]
    with torch.no_grad():
        return model.value_iteration(model.grid_encoder.embed(grid), torch.tensor([target]))[0].numpy()


def descent_right(v: np.ndarray, dist: dict, cell: tuple) -> bool:
    """Whether the free neighbour of cell with the highest v is one BFS step nearer the target."""
    x, y = cell
    nbs = [n for n in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)) if n in dist]
    return dist[max(nbs, key=lambda n: v[n])] == dist[cell] - 1


def probe(model, env_id: str, maps: int) -> tuple[list[float], list[float]]:
    """Per validation map: Spearman(v, -BFS distance to the first goal) over the free cells, and the
    descent accuracy: the share of free cells (the target's neighbours left out) whose free neighbour
    of highest v is one step nearer the target by BFS (what a policy reading v locally needs)."""
    from adaptformer.envs import make_env, reset_with_start
    from adaptformer.envs.cells import cell_distances
    from adaptformer.envs.state import remaining_goals
    from adaptformer.evaluation.protocol import VAL_SEED_BASE

    cors, descents = [], []
    for seed in range(VAL_SEED_BASE, VAL_SEED_BASE + maps):
        env = make_env(env_id)
        with contextlib.redirect_stdout(io.StringIO()):
            reset_with_start(env, seed, 0)
        u = env.unwrapped
        target = tuple(int(v) for v in remaining_goals(env)[0])
        dist = cell_distances(free_map(u), target)
        v = value_map(model, u, target)
        cells = [c for c in dist if c != target]
        cors.append(np.corrcoef(ranks(np.array([v[c] for c in cells])), ranks(np.array([-dist[c] for c in cells])))[0, 1])
        descents.append(float(np.mean([descent_right(v, dist, c) for c in cells if dist[c] >= 2])))
        env.close()
    return cors, descents


def crosstab(model, results: str, episodes: int) -> dict:
    """Over the successful episodes of a saved run (``adaptformer test --out``), each step taken with 9
    or more steps of the remaining BFS optimum to go: is the map's descent right at that cell (toward
    the BFS-nearest remaining goal), and did the step shorten, keep or lengthen the optimum?"""
    from adaptformer.envs.cells import cell_distances
    from adaptformer.envs.state import remaining_goals
    from adaptformer.evaluation.replay import load_episodes, optimum_steps

    def right_here(env):
        """The descent at the agent's cell toward its BFS-nearest remaining goal; None where undefined."""
        u = env.unwrapped
        free, pos = free_map(u), tuple(int(v) for v in u.agent_pos)
        near = min(((g, d) for g in (tuple(map(int, g)) for g in remaining_goals(env))
                    if pos in (d := cell_distances(free, g))), key=lambda gd: gd[1][pos], default=None)
        if near is None or near[1][pos] < 2:
            return None
        return descent_right(value_map(model, u, near[0]), near[1], pos)

    _, eps = load_episodes(results)
    tab: dict = {}
    for ep in [e for e in eps if e.get("success")][:episodes]:
        right: list = []
        steps = optimum_steps(ep, before_step=lambda env: right.append(right_here(env)))
        for i, (_, _, before, after) in enumerate(steps):
            if before is None or before < 9 or after is None or right[i] is None:
                continue
            key = ("map right" if right[i] else "map wrong",
                   "lengthen" if after > before else "keep" if after == before else "shorten")
            tab[key] = tab.get(key, 0) + 1
    return tab


def fit(steps: int, lr: float, seed: int, K: int):
    """A fresh module with configs/maze.yaml's model, its value map fitted by the value_supervision loss alone."""
    from adaptformer.data.datamodule import AdaptformerDataModule
    from adaptformer.training.module import AdaptformerModule

    dm = AdaptformerDataModule("GoToObjMazeS4", episodes=500, horizon=8, batch_size=64)
    dm.prepare_data()
    dm.setup("fit")
    torch.manual_seed(seed)
    module = AdaptformerModule(grid_size=dm.grid_size, vocab_size=dm.vocab_size, horizon=8, value_iteration=K,
                               value_supervision=1.0, plugins={},
                               goal_source="oracle")
    model = module.model
    enc = model.grid_encoder
    params = [*enc.obj.parameters(), *enc.color.parameters(), *enc.state.parameters(),
              *model.value_iteration.parameters()]
    opt = torch.optim.Adam(params, lr=lr)
    g = torch.Generator().manual_seed(seed)
    t0 = time.time()
    for step in range(steps):
        batch = dm.train_set.batch(torch.randint(0, len(dm.train_set), (64,), generator=g))
        parts = module._value_losses(batch, training=False)
        loss = parts["value_loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % max(1, steps // 8) == 0 or step == steps - 1:
            print(f"  step {step}: value loss {float(loss):.4f} ({time.time() - t0:.0f} s)", flush=True)
    return model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--ckpt", help="a checkpoint trained with model.value_iteration > 0")
    src.add_argument("--fit-steps", type=int, help="fit a fresh value module for this many batches instead")
    ap.add_argument("--iterations", type=int, default=20, help="K, with --fit-steps")
    ap.add_argument("--lr", type=float, default=3e-3, help="Adam's, with --fit-steps")
    ap.add_argument("--seed", type=int, default=0, help="with --fit-steps")
    ap.add_argument("--crosstab", metavar="RESULTS", help="with --ckpt: a saved run of it (adaptformer test --out): "
                    "the steps taken 9+ from the goal, by whether the map's descent is right there")
    ap.add_argument("--episodes", type=int, default=40, help="with --crosstab: successful episodes read")
    ap.add_argument("--env", default="GoToObjMazeS4G2")
    ap.add_argument("--maps", type=int, default=20)
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.ckpt:
        from adaptformer.training.checkpoint import load_module

        model = load_module(args.ckpt).eval().model
        if getattr(model, "value_iteration", None) is None:
            raise SystemExit(f"{args.ckpt}: trained without model.value_iteration; nothing to probe")
        what = args.ckpt
    else:
        model = fit(args.fit_steps, args.lr, args.seed, args.iterations).eval()
        what = f"the value map (K={args.iterations}) fitted for {args.fit_steps} batches, lr {args.lr}, seed {args.seed}"
    if args.crosstab:
        if not args.ckpt:
            raise SystemExit("--crosstab reads a checkpoint's map: give --ckpt")
        tab = crosstab(model, args.crosstab, args.episodes)
        for m in ("map right", "map wrong"):
            n = sum(v for k, v in tab.items() if k[0] == m)
            shares = ", ".join(f"{k[1]} {100 * v / max(n, 1):.1f} %" for k, v in sorted(tab.items()) if k[0] == m)
            print(f"{args.crosstab}: steps 9+ from the goal where the {m}: {n} ({shares})")
        return
    cors, descents = probe(model, args.env, args.maps)
    print(f"{what}\n{args.env}, {len(cors)} validation maps: Spearman(v, -BFS distance to the first goal) over the "
          f"free cells: mean {np.mean(cors):.3f}, min {np.min(cors):.3f}, max {np.max(cors):.3f}; descent accuracy "
          f"(the highest-v free neighbour is one step nearer): mean {np.mean(descents):.3f}, min {np.min(descents):.3f}")


if __name__ == "__main__":
    main()
