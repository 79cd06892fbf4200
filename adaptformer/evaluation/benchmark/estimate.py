"""What `--dry-run`'s wall-time estimate rests on, and `--calibrate`: the estimate scaled to this machine.

The expected minutes of configs/benchmark.yaml were recorded on one machine under one load
(``minutes_basis`` there says which and how). ``--calibrate`` trains the reference training named there
for two short epochs on this machine, with the threads a lane gets here, and scales every expected
minute by its seconds per batch here over those recorded (the recorded seconds include the fit's
start-up, validation and rollouts, the timed batches do not).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass

import adaptformer.evaluation.benchmark.jobs as _jobs
from adaptformer.configs import missing_hint, shown
from adaptformer.evaluation.benchmark.jobs import BenchmarkError

CALIBRATION_BATCHES = 15  # per epoch; the first epoch warms up, the second is timed
CALIBRATION_TIMEOUT = 600  # seconds


@dataclass(frozen=True)
class Basis:
    source: str
    measured: str
    config: str
    method: str
    train_seconds: float
    batches: int

    @property
    def recorded_per_batch(self) -> float:
        return self.train_seconds / self.batches


@dataclass(frozen=True)
class Calibration:
    factor: float  # minutes here / minutes recorded
    per_batch: float  # seconds per batch here
    batches: int  # batches timed
    threads: str


def read_basis() -> Basis:
    """configs/benchmark.yaml's ``minutes_basis`` (one line naming the problem where it is missing or bad)."""
    import yaml

    path = _jobs.CONFIG_DIR / "benchmark.yaml"
    try:
        spec = (yaml.safe_load(path.read_text()) or {}).get("minutes_basis")
        ref = spec["reference"]
        basis = Basis(str(spec["source"]), str(spec["measured"]), str(ref["config"]), str(ref["method"]),
                      float(ref["train_seconds"]), int(ref["batches"]))
        if basis.train_seconds <= 0 or basis.batches < 1:
            raise ValueError("reference train_seconds and batches must be > 0")
    except (OSError, yaml.YAMLError) as e:
        raise BenchmarkError(f"cannot read {shown(path)} ({type(e).__name__}): "
                             f"{missing_hint(_jobs.CONFIG_DIR)}") from None
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        problem = f"no {e.args[0]!r}" if isinstance(e, KeyError) else " ".join(str(e).split())
        raise BenchmarkError(f"{shown(path)}: minutes_basis: {problem} (it needs source, measured and reference: "
                             "{config, method, train_seconds, batches}): fix the file or restore it "
                             "(git checkout -- configs/benchmark.yaml)") from None
    return basis


def lane_threads(lanes: int) -> str | None:
    """OMP_NUM_THREADS of one training under --jobs lanes, as the run sets it (None: unset, every core)."""
    if lanes > 1:
        return os.environ.get("OMP_NUM_THREADS") or str(max(1, (os.cpu_count() or 1) // lanes))
    return os.environ.get("OMP_NUM_THREADS")


def _reference_data_args(row: dict, tmp: str) -> list[str]:
    """``--data.data_root TMP`` where the reference's dataset is not in the data root (generated there
    for the calibration and removed with it): a dry run writes nothing of its own."""
    from adaptformer.data.storage import dataset_path, is_complete

    data = row.get("data") or {}
    if data.get("dataset"):
        return []
    try:
        path = dataset_path(str(data.get("env")), str(data.get("expert", "bot")), int(data.get("episodes", 500)),
                            int(data.get("seed", 0)), data.get("data_root"))
    except (TypeError, ValueError):
        return ["--data.data_root", tmp]
    return [] if is_complete(path) else ["--data.data_root", tmp]


def calibrate(basis: Basis, lanes: int, batches: int = CALIBRATION_BATCHES) -> Calibration:
    """Train the reference for two epochs of ``batches`` batches here (no validation, logger or checkpoint)
    and compare its second epoch's seconds per batch with the recorded ones."""
    import yaml

    from adaptformer.training.progress import read_epoch_lines

    row_path = _jobs.CONFIG_DIR / f"{basis.config}.yaml"
    overlay = _jobs.CONFIG_DIR / "methods" / f"{basis.method}.yaml"
    for p in (row_path, overlay):
        if not p.is_file():
            raise BenchmarkError(f"--calibrate: the reference training's config {shown(p)} is missing: "
                                 f"fix minutes_basis.reference in configs/benchmark.yaml")
    threads = lane_threads(lanes)
    env = dict(os.environ)
    if threads is not None:
        env["OMP_NUM_THREADS"] = threads
    with tempfile.TemporaryDirectory(prefix="adaptformer-calibrate-") as tmp:
        cmd = [sys.executable, "-m", "adaptformer.cli", "fit", "--config", str(row_path), "--config", str(overlay),
               "--trainer.max_epochs", "2", "--trainer.limit_train_batches", str(batches),
               "--trainer.limit_val_batches", "0", "--trainer.num_sanity_val_steps", "0",
               "--trainer.logger", "false", "--trainer.enable_checkpointing", "false", "--trainer.callbacks=[]",
               "--trainer.enable_model_summary", "false", "--trainer.default_root_dir", tmp,
               *_reference_data_args(yaml.safe_load(row_path.read_text()) or {}, tmp)]
        print(f"calibrating: {batches * 2} batches of {shown(row_path)} + {shown(overlay)} on this machine ...",
              file=sys.stderr, flush=True)
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=CALIBRATION_TIMEOUT)
        except subprocess.TimeoutExpired:
            raise BenchmarkError(f"--calibrate: the reference training ran past {CALIBRATION_TIMEOUT} s; "
                                 "run --dry-run without --calibrate") from None
    lines = read_epoch_lines(proc.stdout)
    if proc.returncode or len(lines) < 2 or lines[-1][1] < 1:
        tail = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        why = tail[-1].removeprefix("adaptformer: error: ") if tail else f"exit {proc.returncode}"
        raise BenchmarkError(f"--calibrate: the reference training failed ({why}); "
                             "run --dry-run without --calibrate")
    (_, _, first), (_, n, second) = lines[-2], lines[-1]
    per_batch = max(second - first, 1e-3) / n
    return Calibration(per_batch / basis.recorded_per_batch, per_batch, n,
                       f"{threads} thread{'s' if threads != '1' else ''}" if threads else "every core")


def estimate_note(basis: Basis, calibration: Calibration | None) -> str:
    """What the estimate rests on, in the words the dry run prints after it."""
    recorded = f"configs/benchmark.yaml minutes: {basis.source}, {basis.measured}"
    if calibration is None:
        return f"at the recorded speed ({recorded}; not measured on this machine: --calibrate scales them to it)"
    c = calibration
    reference = f"{shown(_jobs.CONFIG_DIR / f'{basis.config}.yaml')} + {basis.method}"
    return (f"on this machine (the recorded minutes x {c.factor:.2f}: {reference} trained {c.batches} batches here "
            f"at {c.per_batch:.2f} s each with {c.threads}, against {basis.recorded_per_batch:.2f} s each recorded, "
            f"{basis.train_seconds:.0f} s for {basis.batches} batches with the fit's start-up, validation and "
            f"rollouts; {recorded})")
