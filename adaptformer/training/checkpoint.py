"""Loading trained checkpoints with one-line errors for missing, corrupt or incompatible files."""

from __future__ import annotations

import os
from pathlib import Path

import torch

from adaptformer import shorten
from adaptformer.training.interrupt import newest_last_checkpoint
from adaptformer.training.module import AdaptformerModule, check_schema_version
from adaptformer.training.retired import RetiredOptionError, drop_retired


class CheckpointError(ValueError):
    """A checkpoint that cannot be used, with the reason and the fix in one line."""


def resolve_checkpoint(path: str | os.PathLike) -> Path:
    """A checkpoint file as it is, or the checkpoint of the one run a folder holds.

    The run is the one folder at or below ``path`` that holds ``*.ckpt`` files (its own, or those of
    its ``checkpoints/`` or ``version_N/checkpoints/``); of these, the newest ``last.ckpt`` (or
    ``last-vN.ckpt``, as a resume takes it), else the newest ``.ckpt``. A folder with checkpoints in
    several folders (a parent of several runs or logger versions) is an error naming some of them:
    which one was meant is not guessed."""
    p = Path(path)
    if p.is_dir():
        folders: dict[Path, list[Path]] = {}
        for f in p.rglob("*.ckpt"):
            if f.is_file():
                folders.setdefault(f.parent, []).append(f)
        if not folders:
            raise CheckpointError(f"no .ckpt file under {p}: train one with `adaptformer fit --config ...`")
        if len(folders) > 1:
            runs = sorted(folders)
            named = ", ".join(str(d) for d in runs[:3]) + (f" and {len(runs) - 3} more" if len(runs) > 3 else "")
            raise CheckpointError(f"{p} holds the checkpoints of {len(runs)} runs ({named}): pass the .ckpt "
                                  "file or the folder of the run you mean")
        ((run, files),) = folders.items()
        return newest_last_checkpoint(run) or max(files, key=lambda f: (f.stat().st_mtime, f.name))
    if not p.exists():
        raise CheckpointError(f"checkpoint {p} does not exist: pass the .ckpt written by `adaptformer fit`")
    return p


def read_checkpoint(path: str | os.PathLike, map_location: str = "cpu") -> dict:
    """The checkpoint's dict (weights only, no code run), or a one-line CheckpointError.

    A damaged file can fail anywhere in the unpickler (EOFError, UnpicklingError, but also
    IndexError, KeyError or UnicodeDecodeError on random bytes): every such failure is reported
    the same way."""
    p = Path(path)
    try:
        raw = torch.load(p, map_location=map_location, weights_only=True)
    except Exception as err:  # noqa: BLE001 - see the docstring
        text = str(err).strip()
        first = text.splitlines()[0] if text else type(err).__name__
        if "WeightsUnpickler error:" in text:  # torch's advice on weights_only is beside the point here
            first = text.split("WeightsUnpickler error:", 1)[1].strip().splitlines()[0] or first
        raise CheckpointError(f"checkpoint {p} is corrupt or not a checkpoint ({shorten(first, 120)}): retrain or restore it") from None
    if not isinstance(raw, dict) or "state_dict" not in raw or "hyper_parameters" not in raw:
        raise CheckpointError(f"{p} is not an adaptformer checkpoint (no state_dict/hyper_parameters)")
    return raw


def load_module(path: str | os.PathLike, map_location: str = "cpu") -> AdaptformerModule:
    """Load an AdaptformerModule, checking the file, its schema version and its contents."""
    p = resolve_checkpoint(path)
    raw = read_checkpoint(p, map_location)
    try:
        check_schema_version(raw)
    except ValueError as err:
        raise CheckpointError(f"{p}: {err}") from None
    # LightningCLI adds private keys (e.g. "_instantiator") to the saved hyperparameters: not init arguments
    hparams = {k: v for k, v in raw["hyper_parameters"].items() if not str(k).startswith("_")}
    try:  # options retired since it was written: dropped where they changed nothing, else one line
        hparams = drop_retired(hparams)
    except RetiredOptionError as err:
        raise CheckpointError(f"{p}: {err}") from None
    try:
        module = AdaptformerModule(**hparams)
    except RetiredOptionError as err:  # a retired plug-in argument it used (training/retired.py)
        raise CheckpointError(f"{p}: {err}") from None
    except (TypeError, ValueError) as err:
        first = shorten(str(err), 200)
        raise CheckpointError(f"{p} has hyperparameters this adaptformer cannot build ({first}): retrain it") from None
    missing, unexpected = module.load_state_dict(raw["state_dict"], strict=False)
    if missing or unexpected:
        raise CheckpointError(
            f"{p} does not match this model ({len(missing)} missing, {len(unexpected)} unexpected weights): "
            "it was written by another adaptformer version; retrain it"
        )
    module.on_load_checkpoint(raw)
    module.eval()
    return module
