"""Training cost of the model options: one policy step (the masked, value and plan losses, backward)
of configs/maze.yaml's model for the paper's model and each value-map option, in CPU time, the
options taken in turn --repeats times and the fastest kept, with ratios to the paper's model.

    python perf/training_step.py [--env GoToObjMazeS4] [--episodes 500] [--batches 10] [--repeats 3]

The value-map rows are measured with the maps computed once per batch and shared by every loss
(``AdaptformerModule.share_value_maps``, today) and computed in each loss (before). The dataset is
generated on first use (``ADAPTFORMER_DATA``). One thread; CPU time, so a shared CPU's waits are left
out. The discriminator and λ1 steps are the same for every row and left out.
"""

from __future__ import annotations

import argparse
import os
import time

import torch

OPTIONS = {  # name -> model overrides
    "paper's model": {},
    "value map 20 + supervision (configs/variants/value_map.yaml)": {"value_iteration": 20, "value_supervision": 1.0},
}


def step_cpu_s(module, batches) -> float:
    """CPU seconds of the policy losses and their backward over ``batches``."""
    module.train()
    t = time.process_time()
    for batch in batches:
        losses = module._masked_losses(batch, training=True)
        loss = losses["nll"] + module.hparams.state_loss_weight * losses["state_nll"]
        for key in ("value_loss", "plan_nll", "plan_state_nll"):
            if key in losses:
                loss = loss + losses[key]
        module.zero_grad(set_to_none=True)
        loss.backward()
    return time.process_time() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--env", default="GoToObjMazeS4")
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--batches", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--data-root", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    import yaml

    from adaptformer.configs import config_path
    from adaptformer.data.datamodule import AdaptformerDataModule
    from adaptformer.training.module import AdaptformerModule

    cfg = yaml.safe_load(config_path("maze.yaml").read_text())
    model_args = {k: v for k, v in cfg["model"].items() if k not in ("planner",)}
    dm = AdaptformerDataModule(env=args.env, episodes=args.episodes, batch_size=cfg["data"]["batch_size"],
                               horizon=cfg["data"]["horizon"], data_root=args.data_root)
    dm.prepare_data()
    dm.setup("fit")
    loader = iter(dm.train_dataloader())
    batches = [next(loader) for _ in range(args.batches)]
    rows = {}
    for name, opts in OPTIONS.items():
        for share in (True, False) if opts else (True,):
            torch.manual_seed(0)
            m = AdaptformerModule(grid_size=dm.grid_size, vocab_size=dm.vocab_size, **model_args, **opts)
            m.share_value_maps = share
            rows[name, share] = m
    times = {key: [] for key in rows}
    for _ in range(args.repeats):
        for key, m in rows.items():
            torch.manual_seed(1)
            times[key].append(step_cpu_s(m, batches))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    first = min(times["paper's model", True]) / args.batches * 1000
    print(f"{args.batches} training batches of {cfg['data']['batch_size']} windows ({args.env}, configs/maze.yaml's "
          f"model), one thread, CPU ms per batch, fastest of {args.repeats}; load average {load:.2f}")
    print(f"{'model':44s} {'maps shared':>18s} {'maps in each loss':>20s}")
    for name, opts in OPTIONS.items():
        cells = []
        for share in (True, False):
            if (name, share) in times:
                ms = min(times[name, share]) / args.batches * 1000
                cells.append(f"{ms:8.1f} ({ms / first:4.2f}x)")
            else:
                cells.append(f"{'-':>15s}")
        print(f"{name:44s} {cells[0]:>18s} {cells[1]:>20s}")


if __name__ == "__main__":
    main()
