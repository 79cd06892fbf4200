"""`adaptformer finetune`: online fine-tuning with hindsight replay from a trained checkpoint, and
`adaptformer finetune report RUN ...`: the learning curve of finished runs (docs/online.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from adaptformer.online.finetune import finetune
from adaptformer.online.runfiles import ENTROPY_READINGS, EVAL_SPLITS, FinetuneSettings


def build_parser() -> argparse.ArgumentParser:
    d = FinetuneSettings(env="")
    p = argparse.ArgumentParser(
        prog="adaptformer finetune", exit_on_error=False,
        description="Alternate rollouts of the checkpoint in a level (the paper's planner, maps of their own), "
                    "a replay buffer of those episodes relabelled in hindsight (a Minari dataset per round), and "
                    "fine-tuning on the buffer mixed with the offline demonstrations; a checkpoint per round. "
                    "The same command resumes a stopped run. `adaptformer finetune report RUN ...` writes the "
                    "learning curve of finished runs.")
    p.add_argument("--ckpt", required=True, help="the trained checkpoint to start from (.ckpt or run folder)")
    p.add_argument("--env", required=True, help="the level the rollouts run in, a row of the checkpoint's level "
                                                "(e.g. GoToObjMazeS4G2Close for a GoToObjMazeS4 checkpoint)")
    p.add_argument("--out", required=True, help="the run folder (buffer/, checkpoints/, eval/, logs/, state.json)")
    p.add_argument("--rounds", type=int, default=d.rounds, help=f"rounds of rollouts and fine-tuning (default {d.rounds})")
    p.add_argument("--episodes", type=int, default=d.episodes, help=f"online episodes per round (default {d.episodes})")
    p.add_argument("--steps", type=int, default=d.steps, help=f"fine-tuning batches per round (default {d.steps})")
    p.add_argument("--batch-size", type=int, default=d.batch_size, help=f"windows per batch (default {d.batch_size})")
    p.add_argument("--online-fraction", type=float, default=d.online_fraction,
                   help=f"share of each batch from the replay buffer, the rest from the demonstrations "
                        f"(default {d.online_fraction})")
    p.add_argument("--buffer", type=int, default=None, help="keep the newest N episodes in the buffer (default: all)")
    p.add_argument("--lr", type=float, default=d.lr, help=f"AdamW learning rate of the fine-tuning (default {d.lr:g})")
    p.add_argument("--seed", type=int, default=d.seed, help="seed of the rollouts' sampling and the fine-tuning")
    p.add_argument("--train-seed", type=int, default=None,
                   help="the training seed of the checkpoint, recorded in the run (for the curve's rows)")
    p.add_argument("--temperature", type=float, default=d.temperature,
                   help=f"sampling temperature of the rollouts (default {d.temperature:g})")
    p.add_argument("--entropy", choices=ENTROPY_READINGS, default=None,
                   help="the entropy constraint's reading in the online phase (default: the checkpoint's)")
    p.add_argument("--beta", type=float, default=None, help="the entropy bound in the online phase (default: the checkpoint's)")
    p.add_argument("--max-steps", type=int, default=None, help="cap of an online episode (default: the level's own)")
    p.add_argument("--cut-loops", action=argparse.BooleanOptionalAction, default=d.cut_loops,
                   help="the buffer keeps each episode without its loops: the steps between a state's first and "
                        "last visit left out (default; --no-cut-loops keeps the episodes as they ran; docs/online.md)")
    p.add_argument("--preset", default=d.preset,
                   help="planner preset of the rollouts (configs/planners/; default paper: no planner plug-in; "
                        "extended adds the MiniGrid rules, a labelled variant)")
    p.add_argument("--planner", action="append", default=[], metavar="KEY=VALUE",
                   help="planner setting of the rollouts on top of the preset (repeatable)")
    p.add_argument("--eval-every", type=int, default=d.eval_every,
                   help="evaluate round 0, every N-th round and the last on the test maps under the paper's planner "
                        "(default 0: never; `adaptformer test --ckpt RUN/checkpoints/round-K.ckpt` does it later)")
    p.add_argument("--eval-env", action="append", default=[], metavar="ROW",
                   help="rows evaluated (repeatable; default: --env)")
    p.add_argument("--eval-episodes", type=int, default=None,
                   help="trajectory rows: maps (x --eval-starts starts); instruction rows: initialisations per seed "
                        "(default: the paper's protocol)")
    p.add_argument("--eval-starts", type=int, default=None, help="start positions per map (default 5)")
    p.add_argument("--eval-split", choices=EVAL_SPLITS, default="test",
                   help="test: the paper's test maps (eval/); val: the validation maps (eval-val/), to choose settings on")
    p.add_argument("--batch-envs", type=int, default=50, help="episodes planned together in one batch")
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's own)")
    p.add_argument("--accelerator", default="auto", help="Lightning accelerator of the fine-tuning (cpu, gpu, auto)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return p


def settings_from(args) -> FinetuneSettings:
    from adaptformer.planner.config import parse_overrides

    return FinetuneSettings(
        env=args.env, rounds=args.rounds, episodes=args.episodes, steps=args.steps, batch_size=args.batch_size,
        online_fraction=args.online_fraction, buffer=args.buffer, lr=args.lr, seed=args.seed,
        temperature=args.temperature, entropy=args.entropy, beta=args.beta, max_steps=args.max_steps,
        preset=args.preset, planner=parse_overrides(args.planner), eval_every=args.eval_every,
        eval_envs=list(args.eval_env), eval_episodes=args.eval_episodes, eval_starts=args.eval_starts,
        eval_split=args.eval_split, cut_loops=args.cut_loops)


def _stop(signum, frame):
    """SIGTERM: a flag the rounds check at their next safe point (a lock-step of the rollouts, a phase);
    the fit in progress stops after its batch through Lightning's own handler."""
    from adaptformer.online.finetune import STOP

    STOP["requested"] = True


def finetune_main(argv: list[str]) -> dict:
    import signal
    import threading

    if argv and argv[0] == "report":
        from adaptformer.online.report import report_main

        return report_main(argv[1:])
    args = build_parser().parse_args(argv)
    if args.batch_envs < 1 or (args.threads is not None and args.threads < 1):
        raise ValueError("--batch-envs and --threads must be >= 1")
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    settings = settings_from(args)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _stop)  # every write is atomic: stopping anywhere loses no finished round
    return finetune(Path(args.ckpt), Path(args.out), settings, train_seed=args.train_seed,
                    batch_envs=args.batch_envs, progress=not args.no_progress, accelerator=args.accelerator,
                    log=lambda msg: print(msg, file=sys.stderr, flush=True))
