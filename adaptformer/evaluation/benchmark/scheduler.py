"""`--jobs N`: each training with its rows as its own `adaptformer benchmark` process, N at a time,
the longest expected first (configs/benchmark.yaml's minutes), and the plan and wall-time estimate
that `--dry-run` prints."""

from __future__ import annotations

import argparse
import heapq
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

from adaptformer.configs import shown
from adaptformer.evaluation.benchmark.cache import find_row, is_row, read_json, row_paths, written_row
from adaptformer.evaluation.benchmark.jobs import (Job, Settings, TrainSpec, expected_minutes, job_settings,
                                                   profile_label)
from adaptformer.evaluation.benchmark.runner import elapsed, settings_args, train_seed
from adaptformer.evaluation.benchmark.training import log_line, run_dir, training_plan

POLL_S = 0.5  # how often running groups are checked


def training_groups(jobs: list[Job]) -> list[tuple[TrainSpec, list[Job]]]:
    """The jobs grouped by the training they share, in order of first appearance."""
    groups: dict[TrainSpec, list[Job]] = {}
    for job in jobs:
        groups.setdefault(job.train, []).append(job)
    return list(groups.items())


def longest_first(groups, minutes: dict) -> list:
    """groups ordered by expected minutes, longest first (ties keep their order)."""
    return sorted(groups, key=lambda g: -expected_minutes(g[0], minutes))


def packed_wall_minutes(costs: list[float], lanes: int) -> float:
    """Wall minutes of running costs (in this order) on `lanes` lanes, each taking the next when free."""
    free = [0.0] * max(1, lanes)
    for c in costs:
        heapq.heappush(free, heapq.heappop(free) + c)
    return max(free)


def group_argv(args: argparse.Namespace, settings: Settings, spec: TrainSpec, jobs: list[Job]) -> list[str]:
    """`adaptformer benchmark` arguments that run exactly one training group (its rows, one method)."""
    argv = ["--table", args.table]
    if args.table == "demos":
        argv += ["--demos", str(spec.demos)]
    else:
        argv += ["--rows", *dict.fromkeys(j.env for j in jobs)]
    argv += ["--methods", spec.method, *settings_args(settings, args.work, args.out), "--no-progress"]
    argv += ["--planners", *dict.fromkeys(j.planner for j in jobs), "--train-seeds", str(train_seed(spec))]
    if args.force:
        argv.append("--force")
    return argv


def group_name(spec: TrainSpec) -> str:
    return (f"{spec.config}__{spec.method}" + (f"__demos{spec.demos}" if spec.demos else "")
            + (f"__seed{spec.seed}" if spec.seed is not None else ""))


def run_parallel(args: argparse.Namespace, groups, work: Path, settings: Settings, minutes: dict,
                 log=None) -> tuple[list[dict], list[str]]:
    """Run each training group as its own `adaptformer benchmark` process, args.jobs at a time, the
    longest expected first; returns the finished entries (read back from the row cache) in job order
    and one line per failed group (its last log line), reported after the others finished."""
    log = log or log_line
    work = Path(work)
    (work / "logs").mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", str(max(1, (os.cpu_count() or 1) // args.jobs)))
    t0, pending = time.perf_counter(), longest_first(groups, minutes)
    running: dict[subprocess.Popen, tuple[str, Path, float, object]] = {}
    failed: list[str] = []
    try:
        while pending or running:
            while pending and len(running) < args.jobs:
                spec, jobs = pending.pop(0)
                proc, meta = _start(args, settings, spec, jobs, work, env)
                running[proc] = meta
                log(f"[benchmark {len(groups) - len(pending)}/{len(groups)}] started {meta[0]} ({len(jobs)} rows, "
                    f"{env['OMP_NUM_THREADS']} threads, log {meta[1]}) [{elapsed(t0)}]")
            time.sleep(POLL_S)
            for proc in [p for p in running if p.poll() is not None]:
                name, path, ts, f = running.pop(proc)
                f.close()
                took = f"{(time.perf_counter() - ts) / 60:.1f} min"
                if proc.returncode:
                    tail = last_line(path)
                    failed.append(f"{name}: {tail}" if ".log" in tail else f"{name}: {tail} (log {path})")
                    log(f"[benchmark] {name} FAILED after {took}: {tail} (log {path}) [{elapsed(t0)}]")
                else:
                    log(f"[benchmark] {name} finished in {took} [{elapsed(t0)}]")
    except KeyboardInterrupt:
        _stop(running)
        raise
    entries = [e for _, jobs in groups for job in jobs
               if is_row(e := read_json(row_paths(work, job)[0]), job_settings(settings, job), job.train.digest())]
    return entries, failed


def _start(args, settings: Settings, spec: TrainSpec, jobs: list[Job], work: Path, env: dict):
    name = group_name(spec)
    path = work / "logs" / f"{name}.log"
    f = open(path, "ab")
    cmd = [sys.executable, "-m", "adaptformer.cli", "benchmark", *group_argv(args, settings, spec, jobs)]
    f.write(f"$ adaptformer benchmark {shlex.join(cmd[4:])}\n".encode())
    f.flush()
    return subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env), (name, path, time.perf_counter(), f)


def _stop(running: dict) -> None:
    """SIGTERM every child (each stops its fit after the batch; finished rows stay cached), then wait."""
    for proc in running:
        proc.send_signal(signal.SIGTERM)
    for proc, (_, _, _, f) in running.items():
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
        f.close()


def last_line(path: Path) -> str:
    try:
        lines = [ln for ln in Path(path).read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return "no log"
    return lines[-1][-300:].removeprefix("adaptformer: error: ") if lines else "no output"


def _found(args, work: Path, job: Job, settings: Settings, digest: str):
    """(entry, tag) of a cached row as find_row, or (entry, "out") for a row of the table under --out."""
    want = job_settings(settings, job)
    entry, tag = find_row(work, job, want, digest)
    if entry is None:
        entry = written_row(args.out, job, want, digest, train_seed(job.train))
        tag = "out" if entry is not None else None
    return entry, tag


def dry_run(args, jobs: list[Job], settings: Settings, minutes: dict) -> None:
    """Print what a run would train and evaluate, what of it is cached, and the expected wall time
    with --jobs lanes (moves and writes nothing)."""
    from adaptformer.evaluation.benchmark.estimate import calibrate, estimate_note, read_basis

    work, lanes = Path(args.work), max(1, args.jobs)
    basis = read_basis()
    calibration = calibrate(basis, lanes) if getattr(args, "calibrate", False) else None
    scale = calibration.factor if calibration is not None else 1.0
    groups = longest_first(training_groups(jobs), minutes) if lanes > 1 else training_groups(jobs)
    if settings.profile is not None:
        print(f"profile {profile_label(settings.profile)}: every training gets --config {shown(settings.profile)} "
              f"after its method overlay (its text is part of each training's configs digest)")
    n_train = n_eval = 0
    costs = []
    for spec, group in groups:
        digest = spec.digest()
        found = [(None, None) if args.force else _found(args, work, j, settings, digest) for j in group]
        todo = sum(entry is None for entry, _ in found)
        rdir = run_dir(work, spec, settings)
        trains, plan = training_plan(rdir, spec, args.force) if todo else (False, " (not needed: its rows are cached)")
        n_train, n_eval = n_train + trains, n_eval + todo
        cost = scale * expected_minutes(spec, minutes) * (1.0 if trains else 0.25 * todo / max(1, len(group)))
        costs.append(cost)
        print(f"train {' + '.join(shown(p) for p in spec.configs)}"
              f"{f' (demos {spec.demos})' if spec.demos else ''}"
              f"{f' (seed {spec.seed})' if spec.seed is not None else ''} [~{cost:.0f} min] -> {rdir}{plan}")
        for j, (entry, tag) in zip(group, found):
            note = "" if entry is None else (" (cached)" if not tag else f" (in {args.out}'s table)" if tag == "out"
                                            else f" (cached as {j.key}@{tag}.json: brought back)")
            print(f"  evaluate {j.key} -> {row_paths(work, j)[0]}{note}")
    wall = packed_wall_minutes(costs, lanes)
    print(f"{len(groups)} trainings ({n_train} to run), {len(jobs)} evaluations ({n_eval} to run); "
          f"expected wall time ~{wall / 60:.1f} h with --jobs {lanes} {estimate_note(basis, calibration)}; "
          f"outputs under {args.out}")
