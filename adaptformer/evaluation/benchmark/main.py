"""`adaptformer benchmark`'s command line: parse, check every name and setting before any work, run
the jobs (in this process or as --jobs N processes), merge the cached rows and write the table."""

from __future__ import annotations

import argparse
import shlex
import threading
from pathlib import Path

from adaptformer.evaluation.benchmark.cache import OUTPUT_JSON, replaced_rows, with_cached_rows
from adaptformer.evaluation.benchmark.jobs import (ABLATIONS, DEMOS_METHODS, DEFAULT_DEMOS, DESCRIPTION, METHODS,
                                                   TABLE1_ROWS, TABLE2_ROWS, TABLES, VARIANTS, BenchmarkError, Settings,
                                                   parse_overrides, plan_jobs, resolve_profile, table_defaults)
from adaptformer.evaluation.benchmark.runner import run_jobs, train_seed
from adaptformer.evaluation.benchmark.scheduler import dry_run, run_parallel, training_groups
from adaptformer.evaluation.benchmark.tables import write_outputs


# ------------------------------------------------------------------ CLI
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="adaptformer benchmark", description=DESCRIPTION)
    p.add_argument("--table", choices=TABLES, default="1", help="what to reproduce (default 1)")
    p.add_argument("--rows", nargs="+", default=None, metavar="ROW",
                   help=f"rows to run (Table 1: {', '.join(TABLE1_ROWS)}; Table 2: {', '.join(TABLE2_ROWS)})")
    p.add_argument("--methods", nargs="+", default=None, metavar="M",
                   help=f"methods (Table 1: {', '.join(METHODS)}; Table 2: adaptformer {' '.join(ABLATIONS)}, "
                        f"and on request the variants {' '.join(VARIANTS)}; "
                        f"demos: {' '.join(DEMOS_METHODS)})")
    p.add_argument("--demos", nargs="+", type=int, default=list(DEFAULT_DEMOS), metavar="N",
                   help="--table demos: numbers of training demonstrations (default 50 100 250 500 1000)")
    p.add_argument("--episodes", type=int, default=None, metavar="N",
                   help="trajectory rows: maps (default 50); instruction rows: initialisations per seed (default 50)")
    p.add_argument("--starts", type=int, default=None, metavar="K", help="start positions per map (default 5)")
    p.add_argument("--seeds", type=int, default=None, metavar="S", help="seed blocks of instruction rows (default 3)")
    p.add_argument("--epochs", type=int, default=None, metavar="E", help="trainer.max_epochs (default: the config's)")
    p.add_argument("--val-maps", type=int, default=None, metavar="N",
                   help="validation maps of the checkpoint-selecting rollouts (default: the config's, 10)")
    p.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                   help="extra fit option, e.g. model.d_model=32 (repeatable; changes the training cache key)")
    p.add_argument("--planner", action="append", default=[], metavar="KEY=VALUE",
                   help="planner setting at evaluation, e.g. iterations=2 or plugins.warm_start={} (repeatable; "
                        "trainings are reused)")
    p.add_argument("--profile", action="append", default=[], metavar="NAME_OR_PATH",
                   help="a config overlay every training gets after its method overlay, e.g. profiles/paper "
                        "(configs/profiles/paper.yaml: the paper's method only) or a path to a YAML file; its text "
                        "is part of each training's cache key (trainings and rows without it are kept apart)")
    p.add_argument("--planners", nargs="+", default=None, metavar="NAME",
                   help="evaluate each row with each of these planners, as separate rows: config (the "
                        "checkpoint's own) or a preset of configs/planners/ (paper: Algorithm 2 and no plug-in; "
                        "extended: the planner plug-ins) (default: the table's in configs/benchmark.yaml)")
    p.add_argument("--train-seeds", nargs="+", type=int, default=None, metavar="S",
                   help="train each method once per seed (seed_everything), each its own row (default: the "
                        "table's in configs/benchmark.yaml; the row config's own seed is its plain training)")
    p.add_argument("--batch-envs", type=int, default=50, help="episodes planned together in one batch")
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="trainings run side by side, each with its rows' evaluations, in its own process, the "
                        "longest expected first (threads: cores / N each unless OMP_NUM_THREADS is set; logs "
                        "under --work/logs/)")
    p.add_argument("--out", default="results", help="folder of the tables and plots (default results)")
    p.add_argument("--work", default="runs/benchmark", help="training runs and cached rows (default runs/benchmark)")
    p.add_argument("--force", action="store_true", help="retrain and re-evaluate even when cached")
    p.add_argument("--dry-run", action="store_true",
                   help="print the planned trainings and evaluations, what is cached and the expected wall time "
                        "with --jobs; run nothing")
    p.add_argument("--calibrate", action="store_true",
                   help="with --dry-run: time a few batches of the reference training of configs/benchmark.yaml's "
                        "minutes_basis on this machine and scale the expected minutes by it (about a minute)")
    p.add_argument("--no-progress", action="store_true", help="no inner progress bars (phase lines only)")
    g = p.add_argument_group("--table landscape")
    g.add_argument("--ckpt", default=None, help="checkpoint to draw (default: train/reuse the row's Adaptformer)")
    g.add_argument("--map-seed", type=int, default=None, help="map seed (default: the first evaluation map)")
    return p


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def benchmark_main(argv: list[str]) -> list[dict]:
    """Run `adaptformer benchmark`. SIGTERM stops it like Ctrl-C: the running fit is stopped after its
    batch (its last.ckpt resumes it), --jobs children are stopped too, finished rows stay cached."""
    import signal

    if threading.current_thread() is not threading.main_thread():
        return _benchmark_main(argv)
    old = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        return _benchmark_main(argv)
    finally:
        signal.signal(signal.SIGTERM, old)


def _benchmark_main(argv: list[str]) -> list[dict]:
    args = build_parser().parse_args(argv)
    if args.calibrate and not args.dry_run:
        raise BenchmarkError("--calibrate scales the estimate of --dry-run: add --dry-run")
    settings = _settings(args)
    command = ("adaptformer benchmark " + shlex.join(argv)).strip() if argv else "adaptformer benchmark"
    if args.table == "landscape":
        from adaptformer.evaluation.benchmark.landscape import landscape_main

        return landscape_main(args, settings, command)
    jobs = plan_jobs(args.table, args.rows, args.methods, args.demos, args.planners, args.train_seeds,
                     profile=settings.profile)
    # reads the table there: an unreadable one fails now, not after the runs
    replaced = replaced_rows(args.table, jobs, settings.eval_settings(), Path(args.out), train_seed)
    if replaced:  # said before any work, so a variant meant to sit beside its baseline can be stopped
        print(f"note: {len(replaced)} row(s) of {Path(args.out) / OUTPUT_JSON[args.table]} were trained "
              f"otherwise and this run's rows replace them there (the table keeps one row per row, method, "
              f"planner and seed; to keep both, give this run its own --out): " + "; ".join(replaced), flush=True)
    minutes = table_defaults(args.table)["minutes"]
    if args.dry_run:
        dry_run(args, jobs, settings, minutes)
        return []
    groups, failed = training_groups(jobs), []
    if args.jobs > 1 and len(groups) > 1:
        entries, failed = run_parallel(args, groups, Path(args.work), settings, minutes)
    else:
        entries = run_jobs(jobs, Path(args.work), settings, out=args.out, force=args.force,
                           progress=not args.no_progress)
    kept: list[str] = []
    entries = with_cached_rows(args.table, entries, Path(args.work), Path(args.out), kept, settings.eval_settings(),
                               settings.profile)
    if kept:
        print(f"note: {len(kept)} row(s) cached in {Path(args.work) / 'rows' / args.table} differ from those of "
              f"{Path(args.out) / OUTPUT_JSON[args.table]} and were not asked for by this run: the written rows are "
              f"kept (to write the cached ones, name them with --rows/--methods/--train-seeds/--planners): "
              + "; ".join(kept), flush=True)
    paths = write_outputs(args.table, entries, Path(args.out), command)
    if failed:  # the rows that did finish are written above
        raise BenchmarkError(f"{len(failed)} of {len(groups)} trainings failed: " + "; ".join(failed))
    print(Path(paths[1]).read_text(), end="")
    print("wrote " + ", ".join(map(str, paths)))
    return entries


def _settings(args: argparse.Namespace) -> Settings:
    """The run's settings, every number and planner override checked (one line each)."""
    for flag in ("episodes", "starts", "seeds", "epochs", "batch_envs", "val_maps", "jobs"):
        v = getattr(args, flag)
        if v is not None and v < 1:
            raise BenchmarkError(f"--{flag.replace('_', '-')} must be >= 1, got {v}")
    if len(args.profile) > 1:
        raise BenchmarkError(f"--profile takes one profile, got {len(args.profile)} ({' '.join(args.profile)}): "
                             "put their keys in one YAML file and pass its path")
    settings = Settings(episodes=args.episodes, starts=args.starts, seeds=args.seeds, epochs=args.epochs,
                        overrides=tuple(parse_overrides(args.override)), batch_envs=args.batch_envs,
                        val_maps=args.val_maps, planner=tuple(args.planner),
                        profile=resolve_profile(args.profile[0]) if args.profile else None)
    if settings.planner:
        from adaptformer.planner.config import parse_overrides as parse_planner_overrides

        parse_planner_overrides(list(settings.planner))  # a bad key or value fails here, before any training
    return settings
