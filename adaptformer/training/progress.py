"""One line per epoch where no terminal shows a progress bar.

``adaptformer fit > log`` (nohup, CI, a job scheduler) writes Lightning's bar into a file, where it
is one carriage-return-separated line that ends with the last epoch, and with
``--trainer.enable_progress_bar false`` (``adaptformer fit --no-progress``) nothing is written at all.
``EpochLines`` prints instead, at the end of every training epoch, one line on stdout (where the bar
would be)::

    epoch 3/20: 155 batches, train/loss 2.314, train/nll 2.101, val/nll 2.442, val/success 0.4, elapsed 412.3 s

with the validation values only in the epochs where they were measured. ``add_epoch_lines`` (called by
the ``adaptformer fit`` command) keeps the bar where stdout is a terminal and the bar is on, and
otherwise takes the bar out and adds these lines, so no config needs to change.
"""

from __future__ import annotations

import math
import re
import sys
import time
from typing import IO, Sequence

import lightning.pytorch as pl
from lightning.pytorch.callbacks import RichProgressBar, TQDMProgressBar

TRAIN_KEYS = ("train/loss", "train/nll")
VAL_KEYS = ("val/nll", "val/success")
_LINE = re.compile(r"^epoch (\d+)(?:/\d+)?: (\d+) batches, .*elapsed ([\d.]+) s$")


def read_epoch_lines(text: str) -> list[tuple[int, int, float]]:
    """(epoch, batches, elapsed seconds) of each line ``EpochLines`` printed in ``text``."""
    return [(int(m[1]), int(m[2]), float(m[3])) for m in map(_LINE.match, text.splitlines()) if m]


def _is_terminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):  # no isatty, or a closed stream
        return False


def _number(value) -> float | None:
    try:
        x = float(value)
    except (TypeError, ValueError, RuntimeError):  # a tensor of more than one element
        return None
    return x if math.isfinite(x) else None


class EpochLines(pl.Callback):
    """At the end of each training epoch, one line on ``stream`` (default stdout; rank 0 only): the
    epoch, the batches this process trained in it, the epoch means of ``train_keys``, the values of
    ``val_keys`` measured in that epoch (a metric logged only every few epochs, as val/success, is left
    out in the others), and the seconds since the fit started."""

    def __init__(self, stream: IO[str] | None = None, train_keys: Sequence[str] = TRAIN_KEYS,
                 val_keys: Sequence[str] = VAL_KEYS):
        self.stream = stream
        self.train_keys, self.val_keys = tuple(train_keys), tuple(val_keys)
        self._t0: float | None = None
        self._batches = 0
        self._before: dict = {}

    def on_train_start(self, trainer, pl_module) -> None:
        self._t0 = time.monotonic()

    def on_train_epoch_start(self, trainer, pl_module) -> None:
        # the values held before this epoch: callback_metrics keeps a key until it is logged again, and
        # a value logged again is a new tensor, which is how a validation value of this epoch (or one a
        # callback logs at its end) is told from one of an earlier epoch
        self._batches, self._before = 0, dict(trainer.callback_metrics)

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        self._batches += 1

    def on_train_epoch_end(self, trainer, pl_module) -> None:
        if not trainer.is_global_zero:
            return
        metrics = trainer.callback_metrics
        epochs = trainer.max_epochs if trainer.max_epochs is not None and trainer.max_epochs > 0 else None
        parts = [f"{self._batches} batches"]
        for key in self.train_keys:
            number = _number(metrics.get(f"{key}_epoch", metrics.get(key)))
            if number is not None:
                parts.append(f"{key} {number:.4g}")
        for key in self.val_keys:
            value = metrics.get(key)
            number = _number(value) if value is not None and value is not self._before.get(key) else None
            if number is not None:
                parts.append(f"{key} {number:.4g}")
        elapsed = time.monotonic() - (self._t0 if self._t0 is not None else time.monotonic())
        parts.append(f"elapsed {elapsed:.1f} s")
        epoch = f"epoch {trainer.current_epoch + 1}" + (f"/{epochs}" if epochs else "")
        stream = self.stream or sys.stdout
        print(f"{epoch}: {', '.join(parts)}", file=stream, flush=True)


def add_epoch_lines(trainer: pl.Trainer, stream: IO[str] | None = None) -> EpochLines | None:
    """Keep Lightning's progress bar where ``stream`` (default stdout, where the bar writes) is a terminal
    and the bar is on; otherwise take the terminal bars (TQDM, Rich) out of ``trainer`` and add an
    ``EpochLines`` writing to ``stream``. Returns the callback added, or None."""
    bar = trainer.progress_bar_callback
    terminal = _is_terminal(stream or sys.stdout)
    if terminal and bar is not None:
        return None
    if any(isinstance(cb, EpochLines) for cb in trainer.callbacks):
        return None
    if not terminal:
        trainer.callbacks[:] = [cb for cb in trainer.callbacks if not isinstance(cb, (TQDMProgressBar, RichProgressBar))]
    lines = EpochLines(stream)
    trainer.callbacks.append(lines)
    return lines
