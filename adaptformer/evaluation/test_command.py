"""`adaptformer test --ckpt PATH`: plan with a trained checkpoint in the env suite under the paper's protocol,
or in any registered BabyAI / MiniGrid level under the protocol a flag names."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from adaptformer import VIEWS

DESCRIPTION = """Plan with a trained checkpoint and report success under the paper's protocol:
trajectory rows 50 maps x 5 start positions (mean and std over maps), instruction rows
3 seeds x 50 initialisations (mean and std over seeds), the random-walk row (MultiRoomN2S4)
150 runs from the level's own start. Maps come from evaluation seeds,
disjoint from training seeds. Writes results.json and results.md to --out.

--env also takes registered gymnasium MiniGrid / BabyAI ids (BabyAI-GoToLocal-v0, ...), planned in under
--protocol (trajectory by default: maps x start positions; instruction: seeds x initialisations), with
the BFS optimum where the search supports the level's mission.

--devices N (and --num-nodes M) shard the maps across N x M processes through Lightning
Fabric's DDP strategy; the figures equal a single-process run exactly."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="adaptformer test", description=DESCRIPTION)
    p.add_argument("--ckpt", required=True, help="checkpoint file (.ckpt) or a run folder holding one")
    p.add_argument("--env", action="append", default=None, metavar="ID",
                   help="env to plan in (repeatable): a suite name or a registered BabyAI-* / MiniGrid-* id; "
                        "default: the test rows of the level the model was trained on")
    p.add_argument("--protocol", choices=("trajectory", "instruction", "runs"), default=None,
                   help="trajectory: --episodes maps x --starts starts (spread over maps); instruction: --seeds "
                        "seeds x --episodes initialisations (spread over seeds); runs: one episode per map from "
                        "the level's own start (default: a suite row's own, trajectory for other levels)")
    p.add_argument("--stochastic", type=float, default=0.0, metavar="P",
                   help="probability that a chosen left/right action is replaced by a uniform pick (0..1)")
    p.add_argument("--episodes", type=int, default=None, metavar="N",
                   help="trajectory rows: maps (x --starts starts); instruction rows: initialisations per seed")
    p.add_argument("--starts", type=int, default=None, metavar="K", help="start positions per map (default 5)")
    p.add_argument("--seeds", type=int, default=None, metavar="S",
                   help="seed blocks of instruction rows (default 3)")
    p.add_argument("--seed", type=int, default=0, help="seed of the planner's sampling")
    p.add_argument("--split", choices=("test", "val"), default="test",
                   help="maps: test (the paper's evaluation seeds) or val (the held-out validation seeds the "
                        "PlannerCallback uses: tune planner settings there, not on the test maps)")
    p.add_argument("--record", type=int, default=0, metavar="N", help="save GIFs of the first N rollouts per env")
    p.add_argument("--out", default=None,
                   help="output folder (default runs/test/<run>__<checkpoint name>, with a -2, -3, ... suffix "
                        "where that one holds results already); an --out holding results needs --overwrite")
    p.add_argument("--overwrite", action="store_true", help="replace the results already in --out")
    p.add_argument("--batch-envs", type=int, default=50, help="episodes planned together in one batch")
    p.add_argument("--iterations", type=int, default=None, help="Gibbs iterations per replan (planner override)")
    p.add_argument("--samples", type=int, default=None, help="parallel chains per env (planner override)")
    p.add_argument("--execute", choices=("first", "horizon"), default=None,
                   help="execute the first planned action or the whole horizon before replanning")
    p.add_argument("--preset", default=None, metavar="NAME",
                   help="a planner preset of configs/planners/ (paper: Algorithm 2 and no plug-in; extended: "
                        "the planner plug-ins), or a preset file's path, over the checkpoint's planner; --planner "
                        "and the flags above override it (default: the checkpoint's own planner)")
    p.add_argument("--planner", action="append", default=[], metavar="KEY=VALUE",
                   help="any PlannerConfig field, e.g. --planner iterations=2 or --planner "
                        "plugins.noop_explore={scope: local} (repeatable)")
    p.add_argument("--view", choices=VIEWS, default=None,
                   help="what the planner sees: full (the whole grid) or agent (what the agent has seen through its "
                        "7x7 view); default and only valid value: the view the checkpoint was trained on")
    p.add_argument("--threads", type=int, default=None,
                   help="torch CPU threads per process (default: torch's own; with --devices > 1 on CPU, cores / devices)")
    p.add_argument("--devices", type=int, default=1,
                   help="processes per node; maps are sharded across them (Lightning Fabric, strategy ddp)")
    p.add_argument("--num-nodes", type=int, default=1, help="nodes (each runs --devices processes)")
    p.add_argument("--accelerator", default="cpu", choices=("cpu", "cuda", "gpu", "mps", "auto"),
                   help="where the model runs (default cpu: planning batches are small)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def default_envs(train_env: str | None) -> list[str]:
    """The evaluation rows of a training level (itself when it is its own test level, or outside the suite)."""
    from adaptformer.envs import ENV_INFO
    from adaptformer.envs.registry import resolve_env

    if train_env is None:
        raise ValueError("the checkpoint does not record its training env: pass --env ID")
    train = resolve_env(train_env)
    if train not in ENV_INFO:
        return [train]
    rows = [n for n, info in ENV_INFO.items() if info.train_level == train and info.split == "test"]
    return rows or [train]


def check_env_fits(module, env_id: str) -> None:
    """One-line error when the env's grid is larger than the model's (it cannot plan there)."""
    from adaptformer.envs import make_env
    from adaptformer.model import check_compatible

    env = make_env(env_id)
    try:
        env.reset(seed=0)
        u = env.unwrapped
        try:
            check_compatible(module.config, (u.width, u.height))
        except ValueError as err:
            raise ValueError(f"cannot test on {env_id}: {err}") from None
    finally:
        env.close()


def default_out(ckpt: Path, root: Path = Path("runs") / "test") -> Path:
    """runs/test/<run>__<stem>: the checkpoint's run folders (not "checkpoints") and file name, so two
    runs' last.ckpt never share a folder; a folder that holds results already gets a -2, -3, ... suffix."""
    ckpt = Path(ckpt).resolve()
    parts = [p for p in ckpt.parent.parts[-4:] if p not in ("checkpoints", "/")][-3:]
    name = "__".join([*parts, ckpt.stem])
    out, k = root / name, 1
    while (out / "results.json").exists():
        k += 1
        out = root / f"{name}-{k}"
    return out


def check_out(out: Path, overwrite: bool) -> None:
    """One line, before any rollout, for an output folder that is a file, cannot be written, or holds
    results that --overwrite was not given for."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file, not a folder: pass a folder path")
    if (out / "results.json").exists() and not overwrite:
        raise ValueError(f"--out {out} already holds results.json: pass another --out, or --overwrite to replace it")
    base = out  # the folder itself, or the nearest one above it that exists: nothing is created here
    while not base.exists() and base != base.parent:
        base = base.parent
    problem = None if base.is_dir() else f"{base} is not a folder"
    if problem is None:
        try:
            probe = base / f".write-test-{os.getpid()}"
            probe.write_text("")
            probe.unlink()
        except OSError as err:
            problem = err.strerror or type(err).__name__
    if problem:
        raise ValueError(f"--out {out} cannot be written ({problem}): pass a folder you can write to")


def test_main(argv: list[str]) -> dict:
    args = build_parser().parse_args(argv)
    if not 0.0 <= args.stochastic <= 1.0:
        raise ValueError(f"--stochastic must be a probability in [0, 1], got {args.stochastic}")
    for flag in ("episodes", "starts", "seeds", "batch_envs", "iterations", "samples", "threads", "devices",
                 "num_nodes"):
        value = getattr(args, flag)
        if value is not None and value < (0 if flag in ("iterations",) else 1):
            raise ValueError(f"--{flag.replace('_', '-')} must be >= 1, got {value}")
    if args.record < 0:
        raise ValueError(f"--record must be >= 0, got {args.record}")

    import torch

    from adaptformer.envs import EVAL_SEED_BASE
    from adaptformer.envs.registry import resolve_env
    from adaptformer.evaluation.protocol import VAL_SEED_BASE, evaluate, row_protocol
    from adaptformer.evaluation.report import code_version, markdown_table
    from adaptformer.planner.build import OWN_PRESET, build_planner, load_preset
    from adaptformer.planner.config import parse_overrides
    from adaptformer.training.checkpoint import load_module, resolve_checkpoint

    if args.threads:
        torch.set_num_threads(args.threads)
    ckpt = resolve_checkpoint(args.ckpt)
    out = Path(args.out) if args.out else default_out(ckpt)
    check_out(out, args.overwrite)  # before the rollouts: their work is never lost to a bad folder
    module = load_module(ckpt)
    env_ids = [resolve_env(e) for e in args.env] if args.env else default_envs(module.train_env)
    for env_id in env_ids:
        check_env_fits(module, env_id)

    preset = load_preset(args.preset if args.preset is not None else OWN_PRESET)
    overrides = {"seed": args.seed, **parse_overrides(args.planner)}
    for key, value in (("iterations", args.iterations), ("n_samples", args.samples), ("execute", args.execute),
                       ("view", args.view)):
        if value is not None:
            overrides[key] = value
    planner = build_planner(module, overrides=overrides, preset=preset)

    rank, world = 0, 1
    if args.devices * args.num_nodes > 1:  # every check above ran before any process is started
        fabric = launch_fabric(args)
        rank, world = fabric.global_rank, fabric.world_size
        module.to(fabric.device)  # the planner reads the device from the model's weights

    t0 = time.perf_counter()
    summaries = evaluate(
        planner, env_ids, stochastic=args.stochastic, out_dir=out, n_maps=args.episodes, n_starts=args.starts,
        n_seeds=args.seeds, batch_envs=args.batch_envs, record=args.record,
        progress=not args.no_progress and rank == 0, rank=rank, world=world,
        seed_base=VAL_SEED_BASE if args.split == "val" else EVAL_SEED_BASE, protocol=args.protocol,
        meta={"checkpoint": str(ckpt), "train_env": module.train_env, "goal_source": planner.goal_source,
              "command": "adaptformer test " + " ".join(argv), "code": code_version(), "split": args.split,
              "preset": args.preset, "view": planner.config.view,
              "protocols": {e: row_protocol(e, args.protocol) for e in env_ids}},
    )
    seconds = time.perf_counter() - t0
    if rank != 0:
        return summaries
    print(markdown_table(summaries), end="")
    print(f"wrote {out / 'results.json'} and {out / 'results.md'} ({seconds:.0f} s)")
    return summaries



def launch_fabric(args):
    """Start the evaluation processes through Lightning Fabric (strategy ddp: this process is rank 0,
    the others rerun the same command; under torchrun or SLURM the processes already exist)."""
    import os

    import torch
    from lightning.fabric import Fabric

    if args.accelerator == "cpu" and not args.threads:
        # one share of the cores per local process, set before the children start so they inherit it
        per_rank = max(1, (os.cpu_count() or 1) // args.devices)
        os.environ.setdefault("OMP_NUM_THREADS", str(per_rank))
        torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))
    fabric = Fabric(accelerator=args.accelerator, devices=args.devices, num_nodes=args.num_nodes, strategy="ddp")
    fabric.launch()
    return fabric
