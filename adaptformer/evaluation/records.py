"""The saved results as records, and the pieces of the tables made of them: what `adaptformer compare`
(adaptformer/evaluation/compare.py) and a study's tables (adaptformer/evaluation/study.py) both use.

A record is one row of a result file: the results.json of `adaptformer test` (a summary per env, the
per-episode records, the command in meta) or the table1.json of `adaptformer benchmark` (rows of env,
method and actions, each with its command), keyed by row_key (env, stochastic actions, maps split).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from types import SimpleNamespace

from adaptformer.evaluation.metrics import summarize
from adaptformer.evaluation.paper import METHOD_LABELS, paper_value

RESULT_FILES = ("results.json", "table1.json")


class CompareError(ValueError):
    """A missing or unreadable result file, or a bad compare.yaml: one line naming it and the fix."""


def read_json(path: Path) -> dict:
    """The JSON object in path, or one line saying what is wrong with the file."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise CompareError(f"{path} does not exist: pass a results.json of `adaptformer test`, a table1.json "
                           "of `adaptformer benchmark` or a folder holding one") from None
    except (OSError, UnicodeDecodeError) as err:
        raise CompareError(f"{path} cannot be read ({err}): pass a readable result file") from None
    except json.JSONDecodeError as err:
        raise CompareError(f"{path} is not valid JSON (line {err.lineno}): regenerate it with the command "
                           "that wrote it") from None
    if not isinstance(data, dict) or not ("summaries" in data or "rows" in data):
        raise CompareError(f"{path} holds neither `summaries` (results.json of `adaptformer test`) nor `rows` "
                           "(table1.json of `adaptformer benchmark`): pass one of those")
    return data


def result_files(path: Path) -> list[Path]:
    """The result file(s) a path names: the file itself, a folder's results.json / table1.json, or
    those of its sub-folders (sorted by name)."""
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise CompareError(f"{path} does not exist: pass a results.json, a table1.json or a folder holding one")
    own = [path / name for name in RESULT_FILES if (path / name).is_file()]
    if own:
        return own
    found = sorted(p for name in RESULT_FILES for p in path.glob(f"*/{name}"))
    if not found:
        raise CompareError(f"{path} holds no results.json or table1.json, nor do its sub-folders: pass the "
                           "--out folder of `adaptformer test` or `adaptformer benchmark`")
    return found


def row_key(env: str, stochastic: bool = False, split: str = "test") -> tuple:
    """(env, stochastic actions, maps split): what the rows of a table are told apart by."""
    return env, bool(stochastic), split


def parse_row(text: str) -> tuple:
    """'ENV', 'ENV stochastic', 'ENV val' or 'ENV stochastic val' -> row_key."""
    env, *flags = str(text).split()
    unknown = set(flags) - {"stochastic", "val", "test"}
    if unknown:
        raise CompareError(f"row {text!r}: unknown word(s) {sorted(unknown)}; write ENV [stochastic] [val]")
    return row_key(env, "stochastic" in flags, "val" if "val" in flags else "test")


def records(path: Path, method: str | None = None, planner: str | None = None) -> dict[tuple, dict]:
    """row_key -> record of one result file: the summary's fields plus env, p (the stochastic level),
    split, method, command, train/eval seconds and, from a results.json, the episodes. ``method``,
    ``planner``: a table1.json's rows of this method / planner preset only (a table1.json with rows
    of both presets and no ``planner`` keeps, per row, the one listed last)."""
    data, out = read_json(path), {}
    if "summaries" in data:
        meta = data.get("meta", {})
        p, split = float(meta.get("stochastic") or 0.0), meta.get("split") or "test"
        for name, s in data["summaries"].items():
            env = name.split(" (")[0]
            out[row_key(env, p > 0, split)] = {
                **s, "env": env, "p": p, "split": split, "method": None, "command": meta.get("command"),
                "episode_list": data.get("episodes", {}).get(name)}
        return out
    for r in data["rows"]:
        if method is not None and r.get("method") != method:
            continue
        if planner is not None and r.get("planner") != planner:
            continue
        stochastic = bool(r.get("stochastic"))
        p = r.get("stochastic_p") if stochastic else 0.0
        out[row_key(r["env"], stochastic)] = {**r, "p": p, "split": "test", "episode_list": None}
    return out


def first_maps(rec: dict, n: int, where: str) -> dict:
    """The record re-summarised over the episodes of its first n map seeds."""
    if rec.get("episode_list") is None:
        raise CompareError(f"{where}: `maps` needs a results.json (with episodes), not a table1.json row")
    seeds = set(sorted({e["seed"] for e in rec["episode_list"]})[:n])
    kept = [e for e in rec["episode_list"] if e["seed"] in seeds]
    return {**rec, **summarize([SimpleNamespace(**e) for e in kept]), "episode_list": kept}


def row_name(key: tuple) -> str:
    """'ENV', 'ENV, validation' (the actions are a column of their own)."""
    env, _, split = key
    return env + (", validation" if split == "val" else "")


def actions_name(key: tuple, rec: dict | None) -> str:
    p = rec.get("p") if rec else None
    return "deterministic" if not key[1] else (f"stochastic {p:g}" if p else "stochastic")


def num(x, digits: int, scale: float = 1.0) -> str:
    """x * scale with digits decimals; '-' for a missing or nan value."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{scale * x:.{digits}f}"


def paper_cell(key: tuple, methods: list[str]) -> str:
    """The paper's success % of each method on the row, '/'-joined; '-' where it reports none."""
    env, stochastic, split = key
    values = [paper_value(env, m, stochastic) if split == "test" else None for m in methods]
    if all(v is None for v in values):
        return "-"
    return "/".join("-" if v is None else f"{100 * v['mean']:.0f}" for v in values)


def paper_head(methods: list[str]) -> str:
    return "paper (" + " / ".join(METHOD_LABELS.get(m, m) for m in methods) + ")"


def cell(rec: dict | None, digits: int, show: list[str]) -> str:
    """Success % of one entry on one row, with the extras `show` names: std, spl, stall, episodes."""
    if rec is None:
        return "-"
    text = num(rec.get("success_mean"), digits, 100)
    if "std" in show:
        text += f" ± {num(rec.get('success_std'), digits, 100)}"
    extra = []
    if "spl" in show:
        extra.append(f"SPL {num(rec.get('spl'), 2)}")
    if "stall" in show:
        extra.append(f"stall {num(rec.get('stall_rate'), 2)}")
    if "episodes" in show:
        extra.append(f"{rec.get('episodes')} episodes")
    return text + (f" ({', '.join(extra)})" if extra else "")


def short_command(rec: dict) -> str:
    """The record's command without its --out and that folder (where the results went, not how they
    were made); the options after it stay."""
    return re.sub(r" --out(?:=| +)\S+", "", rec.get("command") or "")
