"""Loading trained checkpoints with one-line errors for missing, corrupt or incompatible files."""

from __future__ import annotations

import os
from pathlib import Path

import torch

from adaptformer import shorten
from adaptformer.training.module import AdaptformerModule, check_schema_version


class CheckpointError(ValueError):
    """A checkpoint that cannot be used, with the reason and the fix in one line."""


def resolve_checkpoint(path: str | os.PathLike) -> Path:
    """A checkpoint file, or the newest `*.ckpt` (preferring `last.ckpt`) under a run folder."""
    p = Path(path)
    if p.is_dir():
        found = sorted(p.rglob("last.ckpt")) or sorted(p.rglob("*.ckpt"), key=lambda f: f.stat().st_mtime)
        if not found:
            raise CheckpointError(f"no .ckpt file under {p}: train one with `adaptformer fit --config ...`")
        return found[-1]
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
    try:
        module = AdaptformerModule(**hparams)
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
