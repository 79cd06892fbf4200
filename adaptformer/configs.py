"""Where the configs shipped with adaptformer are: the planner presets (planners/), the benchmark's
table settings (benchmark.yaml), its row configs (<row>.yaml) and its method / ablation / variant
overlays (methods/, ablations/, variants/).

They live in the top-level ``configs/`` folder of the repository. A wheel carries a copy of it as
package data, installed as ``adaptformer/_configs/`` (setup.py maps it there); a checkout or an
editable install (``pip install -e .``) reads ``<repository>/configs`` itself. Either way the folder
is found from where the package is, not from the current folder, so `adaptformer test --preset` and
`adaptformer benchmark` work from any folder.

`adaptformer fit` / `validate` take a ``--config`` value that is an existing path as given (relative to
the current folder); any other value names a shipped fit config (fit_config: ``maze``, ``maze.yaml``,
``methods/leap``, ``configs/variants/value_map.yaml``), so that the row configs and their overlays
work from any folder too.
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


# shipped files that are no fit config: the benchmark's table settings and the planner presets; every
# other top-level file is a row config, every other folder one of overlays on a row config
# (`adaptformer fit --config maze --config methods/leap`)
NOT_FIT = ("benchmark.yaml",)
NOT_FIT_FOLDERS = ("planners",)


def overlay_folders(folder: str | os.PathLike | None = None) -> list[str]:
    """The folders of overlays among the shipped configs of ``folder`` (methods, ablations, ...), sorted."""
    folder = Path(folder) if folder is not None else config_dir()
    return sorted(d.name for d in folder.iterdir() if d.is_dir() and d.name not in NOT_FIT_FOLDERS
                  and not d.name.startswith((".", "_")) and any(d.glob("*.yaml"))) if folder.is_dir() else []


def fit_config_names(folder: str | os.PathLike | None = None) -> tuple[list[str], list[str]]:
    """The shipped fit configs of ``folder`` (default config_dir()) by name: the row configs (``maze``,
    ...) and the overlays (``methods/leap``, ...), each sorted."""
    folder = Path(folder) if folder is not None else config_dir()
    rows = sorted(p.stem for p in folder.glob("*.yaml") if p.name not in NOT_FIT)
    overlays = sorted(f"{d}/{p.stem}" for d in overlay_folders(folder) for p in (folder / d).glob("*.yaml"))
    return rows, overlays


def _config_name(value: str) -> str:
    """``value`` as a name relative to the configs folder: without a leading ``configs/`` (the README's
    spelling from the repository root) and without the ``.yaml`` / ``.yml`` suffix."""
    name = value
    while name.startswith("./"):
        name = name[2:]
    name = name.removeprefix("configs/")
    for suffix in (".yaml", ".yml"):
        name = name.removesuffix(suffix)
    return name


def fit_config(value: str, folder: str | os.PathLike | None = None) -> Path | None:
    """The shipped fit config that a ``--config`` value names (``maze``, ``maze.yaml``, ``methods/leap``,
    ``configs/maze.yaml``), or None where it names none."""
    folder = Path(folder) if folder is not None else config_dir()
    rows, overlays = fit_config_names(folder)
    name = _config_name(value)
    return folder / f"{name}.yaml" if name in rows or name in overlays else None


def unknown_fit_config(value: str, folder: str | os.PathLike | None = None) -> str:
    """The one-line error for a ``--config`` value that is neither a file nor a shipped fit config."""
    import difflib

    folder = Path(folder) if folder is not None else config_dir()
    if not folder.is_dir():
        return f"--config {value}: no such file, and {missing_hint(folder)}"
    rows, overlays = fit_config_names(folder)
    name = _config_name(value)
    if ".." not in Path(name).parts and (folder / f"{name}.yaml").is_file():  # a shipped file of another kind
        use = ("adaptformer benchmark reads it" if f"{name}.yaml" in NOT_FIT
               else f"adaptformer test --preset {Path(name).name} plans with it")
        return (f"--config {value}: the shipped {name}.yaml is no fit config ({use}); "
                f"pass a row config ({', '.join(rows)}) or a path to a YAML file")
    close = difflib.get_close_matches(name, rows + overlays, n=1, cutoff=0.6)
    guess = f"did you mean {close[0]}? " if close else ""
    folders = ", ".join(f"{d}/NAME" for d in overlay_folders(folder))
    example = "methods/leap" if "methods/leap" in overlays else (overlays or [""])[0]
    return (f"--config {value}: no such file, and no shipped config of that name; {guess}shipped: "
            f"{', '.join(rows)} (row configs) and the overlays {folders} (e.g. {example}); "
            f"or pass a path to a YAML file")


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
