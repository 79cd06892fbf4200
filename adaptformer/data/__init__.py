"""Demonstration data: mission tokenizer, Minari datasets on disk, demos generation, windows,
and the Lightning DataModule.

Names are imported lazily so that ``adaptformer demos`` does not pay for torch / Lightning.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "MissionTokenizer": "tokenizer",
    "split_clauses": "tokenizer",
    "PAD_ID": "tokenizer",
    "UNK_ID": "tokenizer",
    "DatasetError": "storage",
    "StoredEpisode": "storage",
    "SCHEMA_VERSION": "storage",
    "write_dataset": "storage",
    "load_dataset": "storage",
    "check_metadata": "storage",
    "read_metadata": "storage",
    "dataset_path": "storage",
    "dataset_id": "storage",
    "dataset_name": "storage",
    "data_root": "storage",
    "is_complete": "storage",
    "DemosError": "demos",
    "generate_demos": "demos",
    "ensure_dataset": "demos",
    "collect_episodes": "demos",
    "WorkerError": "demos",
    "demos_main": "demos",
    "WindowDataset": "windows",
    "episode_rtg": "windows",
    "split_episodes": "windows",
    "AdaptformerDataModule": "datamodule",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'adaptformer.data' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{mod}"), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
