"""Resume a fit in the run folder it came from: the same logger version, its metrics kept.

Lightning's loggers open a new ``version_N`` for every fit, so a resumed run used to write its
checkpoints elsewhere and warn that the checkpoint's best-model record ("dirpath has changed") was
not reloaded: a monitored best checkpoint could then be replaced by a worse one. ``continue_run``
points the logger back at the checkpoint's version; Lightning's CSV writer deletes an existing
``metrics.csv`` when it opens, so on every resume (``--ckpt_path`` given) that file is first set
aside as a numbered part, and ``merge_metrics`` joins the parts and the new rows into
``metrics.csv`` when the fit ends (readers such as ``adaptformer probe`` read the parts too, for a
fit stopped before it could merge).
"""

from __future__ import annotations

import csv
import os
import re
from pathlib import Path

_PART = re.compile(r"metrics\.part(\d+)\.csv$")


def continue_run(trainer, ckpt: Path) -> Path | None:
    """Set the trainer's logger to the version folder ``ckpt`` was written in
    (``<save_dir>/<name>/version_K/checkpoints/*.ckpt``); returns that folder, or None where the
    checkpoint is not in one of this logger's version folders (then the logger is left alone)."""
    logger = trainer.logger
    if logger is None or not hasattr(logger, "_version") or getattr(logger, "_version", None) is not None:
        return None
    ckpt = Path(ckpt).resolve()
    version_dir = ckpt.parent.parent if ckpt.parent.name == "checkpoints" else None
    try:
        root = Path(logger.root_dir).resolve()
    except (AttributeError, TypeError):
        return None
    if version_dir is None or version_dir.parent != root or not version_dir.name.startswith("version_"):
        return None
    tail = version_dir.name[len("version_"):]
    logger._version = int(tail) if tail.isdigit() else version_dir.name
    return version_dir


def set_aside_metrics(log_dir) -> None:
    """Rename ``log_dir/metrics.csv`` to the next ``metrics.partN.csv``; called on every resume, after
    ``continue_run``: a resumed fit whose logger writes into the folder of the fit it continues (that
    of ``continue_run``, or a fixed version such as the benchmark's) would otherwise have its earlier
    rows deleted by Lightning's CSV writer."""
    if not log_dir:
        return
    folder = Path(log_dir)
    metrics = folder / "metrics.csv"
    if metrics.is_file():
        parts = [int(m.group(1)) for p in folder.iterdir() if (m := _PART.match(p.name))]
        os.replace(metrics, folder / f"metrics.part{max(parts, default=-1) + 1}.csv")


def metrics_files(log_dir) -> list[Path]:
    """The metrics files of a log folder, oldest first: its set-aside parts, then metrics.csv."""
    folder = Path(log_dir)
    parts = sorted((int(m.group(1)), p) for p in folder.glob("metrics.part*.csv") if (m := _PART.match(p.name)))
    return [p for _, p in parts] + ([folder / "metrics.csv"] if (folder / "metrics.csv").is_file() else [])


def merge_metrics(log_dir) -> None:
    """metrics.csv <- the rows of its parts (oldest first) and its own, under the union of their columns."""
    if not log_dir:
        return
    folder = Path(log_dir)
    files = metrics_files(folder)
    parts = [p for p in files if p.name != "metrics.csv"]
    if not parts:
        return
    rows, keys = [], []
    for f in files:
        with open(f, newline="") as fh:
            reader = csv.DictReader(fh)
            keys += [k for k in (reader.fieldnames or []) if k not in keys]
            rows += list(reader)
    tmp = folder / ".metrics.csv.merge"
    with open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, folder / "metrics.csv")
    for p in parts:
        p.unlink()
