"""Lose no work on SIGTERM or Ctrl-C: stop after the current batch and write last.ckpt there.

Lightning stops a fit on SIGTERM after the batch it is running (``SIGTERMException``); this callback
then writes the run's ``last.ckpt`` (atomically), so the partial epoch is kept and ``--ckpt_path
last`` resumes exactly where the signal came (checkpoints hold the loader position and the random
streams). Ctrl-C takes the same path: the first one asks to stop after the batch, a second one
interrupts at once as before.
"""

from __future__ import annotations

import os
import re
import signal
import threading
from pathlib import Path

import lightning as L
from lightning.pytorch.utilities.exceptions import SIGTERMException

STOPPED_BY = {"signal": None}  # what stopped the last fit: "SIGTERM" or "Ctrl-C" (read by the CLI)


def last_checkpoint_path(trainer) -> Path | None:
    """Where the run's last.ckpt goes: a ModelCheckpoint named "last" or one with save_last."""
    for cb in trainer.checkpoint_callbacks:
        dirpath = getattr(cb, "dirpath", None)
        if not dirpath:
            continue
        if getattr(cb, "filename", None) == "last" or getattr(cb, "save_last", False):
            return Path(dirpath) / f"{getattr(cb, 'CHECKPOINT_NAME_LAST', 'last')}{getattr(cb, 'FILE_EXTENSION', '.ckpt')}"
    return None


LAST_NAME = re.compile(r"last(-v\d+)?\.ckpt")  # ModelCheckpoint's last.ckpt and its versioned copies


def newest_last_checkpoint(root: Path, recursive: bool = False) -> Path | None:
    """The newest last.ckpt (or last-vN.ckpt, which a fit writes beside a last.ckpt it does not own)
    under root, the checkpoint a resume continues from (as Lightning's ckpt_path="last"); None if none."""
    root = Path(root)
    files = root.rglob("last*.ckpt") if recursive else root.glob("last*.ckpt")
    found = [p for p in files if LAST_NAME.fullmatch(p.name) and p.is_file()]
    return max(found, key=lambda p: p.stat().st_mtime) if found else None


def _own_last_checkpoint(trainer, path: Path) -> None:
    """Record path as the checkpoint the "last" callbacks wrote, in the state the interrupt saves.

    A ModelCheckpoint overwrites a file only when it is its own (best_model_path for a callback named
    "last", last_model_path for save_last); a last.ckpt written here before the callback's first save
    would otherwise be versioned around by the resumed fit (last-v1.ckpt), and the next resume would
    start from the stale one."""
    for cb in trainer.checkpoint_callbacks:
        if not getattr(cb, "dirpath", None) or Path(cb.dirpath) != path.parent:
            continue
        if getattr(cb, "filename", None) == "last" and getattr(cb, "monitor", None) is None:
            cb.best_model_path = str(path)
        if getattr(cb, "save_last", False):
            cb.last_model_path = str(path)


class SaveOnInterrupt(L.Callback):
    """On SIGTERM (or a first Ctrl-C) mid-fit, stop after the batch and write last.ckpt."""

    def __init__(self):
        self._previous = None

    def on_fit_start(self, trainer, pl_module) -> None:
        STOPPED_BY["signal"] = None
        if threading.current_thread() is not threading.main_thread():
            return

        def first_ctrl_c(signum, frame):
            STOPPED_BY["signal"] = "Ctrl-C"
            trainer._signal_connector.received_sigterm = True  # Lightning's own stop-after-the-batch flag
            signal.signal(signal.SIGINT, self._previous or signal.default_int_handler)  # a second one is at once

        self._previous = signal.getsignal(signal.SIGINT)
        signal.signal(signal.SIGINT, first_ctrl_c)

    def on_fit_end(self, trainer, pl_module) -> None:
        self._restore()

    def on_exception(self, trainer, pl_module, exception) -> None:
        self._restore()
        if not isinstance(exception, SIGTERMException):
            return  # mid-batch: the state is not a consistent place to resume from
        STOPPED_BY["signal"] = STOPPED_BY["signal"] or "SIGTERM"
        path = last_checkpoint_path(trainer)
        if path is None:
            return
        _own_last_checkpoint(trainer, path)
        tmp = path.with_name(f".{path.name}.interrupt-{os.getpid()}")
        trainer.save_checkpoint(tmp, weights_only=False)  # the full state: a resume needs the optimizers and loops
        if trainer.is_global_zero and tmp.exists():
            os.replace(tmp, path)

    def _restore(self) -> None:
        if self._previous is not None and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None
