"""Where the configs shipped with adaptformer are: the planner presets (planners/), the benchmark's
table settings (benchmark.yaml), its row configs (<row>.yaml) and its method / ablation / variant
overlays (methods/, ablations/, variants/).

They live in the top-level ``configs/`` folder of the repository. A wheel carries a copy of it as
package data, installed as ``adaptformer/_configs/`` (setup.py maps it there); a checkout or an
editable install (``pip install -e .``) reads ``<repository>/configs`` itself. Either way the folder
is found from where the package is, not from the current folder, so `adaptformer test --preset` and
`adaptformer benchmark` work from any folder.

A user's own ``--config FILE`` of `adaptformer fit` is not looked up here: it is a path as given
(LightningCLI's, relative to the current folder).
"""

from __future__ import annotations

import os
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent
SHIPPED = _PACKAGE / "_configs"  # a wheel's copy (package data)
CHECKOUT = _PACKAGE.parent / "configs"  # the repository's own folder (a checkout, an editable install)


def config_dir() -> Path:
    """The folder of the shipped configs: a wheel's package-data copy where it is installed, else the
    checkout's ``configs/`` beside the package. Where neither exists (a broken install) it is the
    checkout's path, so that reading a file there fails with a message naming it (see missing_hint)."""
    return SHIPPED if SHIPPED.is_dir() else CHECKOUT


def config_path(*parts: str) -> Path:
    """A file of the shipped configs, e.g. config_path("planners", "paper.yaml")."""
    return config_dir().joinpath(*parts)


def missing_hint(folder: str | os.PathLike | None = None) -> str:
    """The fix for a shipped config (of ``folder``, default config_dir()) that cannot be read, for the
    end of a one-line error."""
    folder = Path(folder) if folder is not None else config_dir()
    if folder.is_dir():
        return "restore the file (git checkout -- configs/, or reinstall adaptformer)"
    return f"the configs folder {folder} is missing: reinstall adaptformer (pip install -e . in the repository)"


def shown(path: str | os.PathLike) -> str:
    """A path as it is printed and recorded: relative to the current folder where it is below it
    (``configs/maze.yaml`` from the repository root, as the configs were always named), else whole."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except (ValueError, OSError):
        return str(p)
