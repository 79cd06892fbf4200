"""Demonstration generation: run an expert over seeds, keep its successful episodes, store them.

Determinism: candidate episode i uses seed ``seed + i``; seeds are tried in increasing order
and the first ``episodes`` successes are kept (the random walk keeps every episode). Seeds are
handed to the workers in order and their results are consumed in seed order, so the kept
seeds, and the data, are the same for any number of workers.

This module imports no torch, so ``adaptformer demos`` starts fast.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import signal
import sys
import threading
import time
import uuid
from pathlib import Path
from typing import Any, Sequence

from adaptformer import VIEWS

from .storage import (
    DatasetError,
    DatasetExistsError,
    check_metadata,
    data_root,
    dataset_path,
    generate_hint,
    is_complete,
    write_dataset,
)
from .tokenizer import MissionTokenizer
from .workers import WorkerError, WorkerPool

EXPERTS = ("bot", "bfs", "random")


class DemosError(ValueError):
    """Bad request for demonstrations (episodes < 1, unknown expert, unwritable output, ...)."""


class DemosTerminated(SystemExit):
    """SIGTERM while demonstrations were being generated: the workers are stopped, nothing is written
    (exit code 143, as a process ended by SIGTERM)."""

    def __init__(self):
        super().__init__(143)


def _terminate(signum, frame):
    raise DemosTerminated()


def _keep(rec: Any, expert: str) -> bool:
    if rec is None:
        return False
    return expert == "random" or bool(getattr(rec, "success", True))


# ----------------------------------------------------------------------------- workers


def _one(job: tuple) -> Any:
    """Run the expert on one seed; ``None`` when it failed. Level-generation chatter on
    stdout ("Sampling rejected: ...") is swallowed here."""
    env_id, seed, expert, max_steps, view = job
    from adaptformer.envs.experts import expert_episode

    with contextlib.redirect_stdout(io.StringIO()):
        return expert_episode(env_id, seed, expert, max_steps=max_steps, view=view)


def _warm_up() -> None:
    """In each worker before its first job: the expert's imports (gymnasium, MiniGrid, the levels)."""
    import adaptformer.envs.experts  # noqa: F401


class _Pool(WorkerPool):
    """The demonstration workers: ``n`` spawned processes running ``_one``, started and warmed up
    before the first seed is handed out."""

    def __init__(self, n: int, stall_timeout: float):
        super().__init__(n, stall_timeout, _one, _warm_up)


def collect_episodes(
    env_id: str,
    episodes: int,
    expert: str,
    seed: int,
    workers: int = 2,
    progress: bool = True,
    max_steps: int | None = None,
    max_attempts: int | None = None,
    stall_timeout: float = 600.0,
    view: str = "full",
) -> tuple[list[Any], int]:
    """The first ``episodes`` kept episodes over seeds ``seed, seed+1, ...``, and the number of
    seeds tried up to the last kept one. Identical for any ``workers``.

    With ``workers > 1`` the episodes run in spawned worker processes; a worker that dies, or no
    result for ``stall_timeout`` seconds, is a ``WorkerError``. SIGTERM is a ``DemosTerminated``."""
    from tqdm import tqdm

    max_attempts = max_attempts or max(200, 20 * episodes)
    kept: list[Any] = []
    tried = 0
    bar = tqdm(total=episodes, desc=f"demos {env_id} ({expert})", unit="ep", file=sys.stderr,
               disable=not progress, dynamic_ncols=True, leave=False)
    pool = None
    old_term = None
    finished = False
    jobs = ((env_id, s, expert, max_steps, view) for s in range(seed, seed + max_attempts))
    try:
        if workers > 1:
            if threading.current_thread() is threading.main_thread():
                # SIGTERM becomes an exception, so the finally below stops the workers (killed
                # outright, the parent would leave them running)
                old_term = signal.signal(signal.SIGTERM, _terminate)
            pool = _Pool(workers, stall_timeout)
            pool.start()  # every worker up and warmed up before the first seed is handed out
            results = pool.imap(jobs)
        else:
            results = map(_one, jobs)
        for i, rec in enumerate(results):
            tried = i + 1
            if _keep(rec, expert):
                kept.append(rec)
                bar.update(1)
                if len(kept) >= episodes:
                    break
        if len(kept) < episodes:
            raise DemosError(
                f"the {expert} expert succeeded on only {len(kept)} of {max_attempts} seeds of {env_id}; "
                f"ask for fewer episodes or use another expert"
            )
        finished = True
    finally:
        bar.close()
        try:
            if pool is not None:
                pool.close(now=not finished)  # a SIGTERM meanwhile is raised when the workers are gone
        finally:
            if old_term is not None:
                signal.signal(signal.SIGTERM, old_term)
    return kept, tried


# ----------------------------------------------------------------------------- validation


def _validate(env_id: str, episodes: int, expert: str, workers: int) -> str:
    """Check a request; returns the suite's short env name."""
    if not isinstance(episodes, int) or isinstance(episodes, bool) or episodes < 1:
        raise DemosError(f"--episodes must be an integer >= 1, got {episodes!r}")
    from adaptformer.envs.experts import ExpertError, parse_expert

    try:
        parse_expert(expert)
    except ExpertError as e:
        raise DemosError(str(e)) from None
    if not isinstance(workers, int) or workers < 1:
        raise DemosError(f"--workers must be an integer >= 1, got {workers!r}")
    from adaptformer.envs import short_name

    # Raises adaptformer.envs.UnknownEnvError (with suggestions) for a bad id.
    return short_name(env_id)


def _env_spec(name: str):
    """The suite id's EnvSpec with the SymbolicObservation wrapper, so `recover_environment()` of the
    dataset observes what it recorded; None where it cannot be serialised."""
    try:
        import dataclasses

        import gymnasium as gym
        from gymnasium.envs.registration import WrapperSpec

        from adaptformer.envs import G_MAX, full_id

        wrapper = WrapperSpec("SymbolicObservation", "adaptformer.envs.wrappers:SymbolicObservation",
                              {"g_max": int(G_MAX)})
        spec = dataclasses.replace(gym.spec(full_id(name)), additional_wrappers=(wrapper,))
        spec.to_json()
        return spec
    except Exception:
        return None


def _check_writable(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".write-test-{os.getpid()}-{uuid.uuid4().hex[:6]}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise DemosError(f"cannot write to the output folder {folder}: {e.strerror or e}") from None


# ----------------------------------------------------------------------------- API


def generate_demos(
    env_id: str,
    episodes: int,
    expert: str = "bot",
    seed: int = 0,
    out: str | os.PathLike | None = None,
    workers: int = 2,
    progress: bool = True,
    *,
    max_steps: int | None = None,
    overwrite: bool = False,
    view: str = "full",
) -> Path:
    """Generate ``episodes`` expert demonstrations of ``env_id`` and write them atomically.

    ``out`` is the dataset root (default ``$ADAPTFORMER_DATA`` or ``./data/datasets``); the
    dataset goes to ``<out>/adaptformer/<Env>-<expert>-<episodes>-s<seed>-v0``, which is
    returned. An existing complete dataset for the same request is returned as is unless
    ``overwrite``. ``view``: the states the episodes record (``full``, the whole grid; ``agent``, what the
    agent has seen, envs/view.py; its dataset's name says ``agentview``). Raises ``DemosError`` / ``DatasetError`` (one line) on bad input and
    ``adaptformer.envs.UnknownEnvError`` for an unknown env id.
    """
    env_id = _validate(env_id, episodes, expert, workers)
    from adaptformer.envs.view import check_view

    try:
        check_view(view)
    except ValueError as e:
        raise DemosError(str(e)) from None
    path = dataset_path(env_id, expert, episodes, seed, out, view)
    expected = {"expert": expert, "seed": seed, "episodes": episodes, "view": view}
    if is_complete(path) and not overwrite:
        check_metadata(path, env_id, expected)
        return path
    _check_writable(path.parent)
    t0 = time.perf_counter()
    from adaptformer.envs import ExpertError, check_expert

    try:
        check_expert(env_id, expert)  # here, not in each worker
        records, tried = collect_episodes(
            env_id, episodes, expert, seed, workers=workers, progress=progress,
            max_steps=max_steps, view=view,
        )
    except ExpertError as e:
        raise DemosError(str(e).splitlines()[0]) from None
    seconds = time.perf_counter() - t0
    n_success = sum(bool(getattr(r, "success", False)) for r in records)
    lengths = [int(len(r.actions)) for r in records]
    extra = {
        "seeds_tried": tried,
        "expert_success_rate": (n_success / tried) if tried else 0.0,
        "mean_length": sum(lengths) / len(lengths),
        "max_steps": max_steps,
        "view": view,
        "generation": {"workers": workers, "seconds": round(seconds, 3)},
    }
    try:
        write_dataset(records, path, env_id=env_id, expert=expert, seed=seed,
                      tokenizer=MissionTokenizer(), extra=extra, overwrite=overwrite,
                      env_spec=_env_spec(env_id))
    except DatasetExistsError:
        # Written concurrently by another process for the same request: same seeds, same data.
        check_metadata(path, env_id, expected)
    return path


def ensure_dataset(
    env_id: str,
    episodes: int,
    expert: str = "bot",
    seed: int = 0,
    root: str | os.PathLike | None = None,
    *,
    workers: int = 2,
    progress: bool = True,
    view: str = "full",
) -> Path:
    """Path of the dataset for this request, generating it first when it does not exist.

    An existing dataset is checked against the request (env, expert, seed, episodes, schema
    version) and a mismatch is a ``DatasetError``.
    """
    from adaptformer.envs import short_name

    env_id = short_name(env_id)
    path = dataset_path(env_id, expert, episodes, seed, root, view)
    if path.parent.is_dir():
        from adaptformer.data.storage import _clean_stale_tmp

        _clean_stale_tmp(path.parent)  # what killed writes left, also where this dataset is already there
    if path.exists():
        check_metadata(path, env_id, {"expert": expert, "seed": seed, "episodes": episodes, "view": view})
        return path
    return generate_demos(env_id, episodes, expert, seed, root, workers=workers, progress=progress, view=view)


# ----------------------------------------------------------------------------- CLI


def build_parser(prog: str = "adaptformer demos") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description="Generate expert demonstrations as a Minari dataset.")
    p.add_argument("--env", required=True, help="suite env id (see adaptformer.envs.list_envs())")
    p.add_argument("--episodes", type=int, default=500, help="number of kept episodes (default 500)")
    p.add_argument("--expert", default="bot", help=f"one of {', '.join(EXPERTS)} (default bot), or bot_noiseP / bfs_noiseP: "
                   "that expert with a random turn or step instead of its action with probability P")
    p.add_argument("--seed", type=int, default=0, help="first seed; episode i uses seed+i, failures skipped (default 0)")
    p.add_argument("--out", default=None, help="dataset root (default $ADAPTFORMER_DATA or ./data/datasets)")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--max-steps", type=int, default=None, help="episode step cap passed to the expert")
    p.add_argument("--view", default="full", choices=VIEWS, help="what the recorded states hold: full (the whole grid, "
                   "default) or agent (the cells the agent has seen through its 7x7 view)")
    p.add_argument("--overwrite", action="store_true", help="regenerate even if the dataset exists")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.error = _one_line_error(p)  # type: ignore[method-assign]
    return p


def _one_line_error(parser: argparse.ArgumentParser):
    def error(message: str):
        print(f"{parser.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)

    return error


def demos_main(argv: Sequence[str] | None = None) -> int:
    """``adaptformer demos ...``: print one summary line; one error line and exit 2 on bad input."""
    args = build_parser().parse_args(argv)
    try:
        from adaptformer.envs import UnknownEnvError
    except Exception:  # pragma: no cover - envs package broken
        UnknownEnvError = LookupError  # type: ignore[misc,assignment]
    t0 = time.perf_counter()
    try:
        path = generate_demos(
            args.env, args.episodes, args.expert, args.seed, args.out, workers=args.workers,
            progress=not args.no_progress, max_steps=args.max_steps, overwrite=args.overwrite, view=args.view,
        )
        meta = check_metadata(path)
    except (DemosError, DatasetError, UnknownEnvError, WorkerError) as e:
        msg = str(e.args[0]) if isinstance(e, KeyError) and e.args else str(e)
        print(f"adaptformer demos: error: {msg.splitlines()[0] if msg else type(e).__name__}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("adaptformer demos: interrupted; no dataset was written", file=sys.stderr)
        return 130
    except DemosTerminated:
        print("adaptformer demos: stopped by SIGTERM; no dataset was written", file=sys.stderr)
        return 143
    secs = time.perf_counter() - t0
    rate = meta.get("expert_success_rate")
    mean_len = meta.get("mean_length")
    rate_s = f"{100 * rate:.1f}% over {meta.get('seeds_tried')} seeds" if rate is not None else "n/a"
    len_s = f"{mean_len:.1f}" if mean_len is not None else "n/a"
    print(
        f"{path}: {meta.get('episodes')} episodes of {meta.get('env_id')} ({meta.get('expert')}), "
        f"expert success {rate_s}, mean length {len_s} steps, {secs:.1f} s"
    )
    return 0


__all__ = [
    "EXPERTS", "DemosError", "WorkerError", "collect_episodes", "generate_demos", "ensure_dataset",
    "demos_main", "build_parser", "generate_hint", "data_root",
]
