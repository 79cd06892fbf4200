"""A study's tables as data: the compare.yaml of a results/ folder, and the markdown it gives.

compare.yaml (every path relative to the file's folder; `tables` may be left out for one table whose
keys are then at the top level):

    title: heading of the file                      # optional, written as "# title"
    tables:
      - intro: text written above the table         # optional
        by: setting | env                           # one row per entry (default) | one row per env
        label: first column's heading               # default "planner setting" / "row"
        digits: 1                                   # decimals of success % and lengths
        count: maps | runs | episodes               # by setting: "success % (N maps)", no episodes column
        columns: [success, episodes, spl, length, stall, command]   # by setting: the columns, in order
        show: [std, spl, stall, episodes]           # by env: what each cell adds to its success %
        rows: [ENV, ENV stochastic, ENV val]        # which rows, in order (default: every row found)
        paper: [adaptformer, leap]                  # by env: the paper's success % of these methods
        episodes: true                              # by env: episodes of the first entry holding the row
        entries:
          - label: row or column name               # default: its name
            path: sub/folder                        # or paths: [...] (later ones override earlier rows)
            name: id for pairs                      # default: the first path
            method: leap                            # table1.json rows of this method only
            planner: paper                          # table1.json rows of this planner preset only
            envs: [ENV, ...]                        # only these envs
            maps: 20                                # only the first N map seeds (summary recomputed)
            show: [stall]                           # by env: this column's extras
            commands: true                          # list its rows' commands below the table
        pairs:                                      # the same episodes under two entries
          - {a: NAME, b: NAME, label: b against a}  # "won": failed in a, succeeded in b
"""

from __future__ import annotations

from pathlib import Path

from adaptformer.evaluation.records import (
    CompareError, actions_name, cell, first_maps, num, paper_cell, paper_head, parse_row, records,
    result_files, row_name, short_command)

STUDY_FILE = "compare.yaml"
TABLE_KEYS = {"intro", "by", "label", "digits", "count", "columns", "show", "rows", "paper", "episodes",
              "entries", "pairs"}
ENTRY_KEYS = {"label", "path", "paths", "name", "method", "planner", "envs", "maps", "show", "commands"}
SHOW = ("std", "spl", "stall", "episodes")
COLUMNS = {"success": "success %", "episodes": "episodes", "spl": "SPL",
           "length": "successful length / BFS optimum", "stall": "stall rate", "command": "command"}


def _check_keys(d, allowed: set, where: str) -> dict:
    if not isinstance(d, dict):
        raise CompareError(f"{where}: expected a mapping of keys, got {type(d).__name__}")
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise CompareError(f"{where}: unknown key(s) {unknown}; known: {', '.join(sorted(allowed))}")
    return d


def _check_table(t: dict, where: str) -> dict:
    _check_keys(t, TABLE_KEYS, where)
    if t.get("by", "setting") not in ("setting", "env"):
        raise CompareError(f"{where}: by must be setting or env, got {t['by']!r}")
    for key, allowed in (("show", SHOW), ("columns", tuple(COLUMNS))):
        bad = sorted(set(t.get(key) or []) - set(allowed))
        if bad:
            raise CompareError(f"{where}: {key} {bad} unknown; choose from {', '.join(allowed)}")
    entries = t.get("entries")
    if not isinstance(entries, list) or not entries:
        raise CompareError(f"{where}: needs `entries`, a list of {{label, path}}")
    for i, e in enumerate(entries, 1):
        _check_keys(e, ENTRY_KEYS, f"{where}, entry {i}")
        if not (e.get("path") or e.get("paths")):
            raise CompareError(f"{where}, entry {i}: needs `path` (or `paths`)")
    return t


def read_study(path: Path) -> dict:
    """The checked contents of a compare.yaml: {"title", "tables": [table, ...]}."""
    import yaml

    try:
        spec = yaml.safe_load(Path(path).read_text())
    except OSError as err:
        raise CompareError(f"{path} cannot be read ({err.strerror}): pass a study folder or its compare.yaml") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = f" at line {mark.line + 1}" if mark is not None else ""
        raise CompareError(f"{path} is not valid YAML{line}: fix the file") from None
    spec = _check_keys(spec, TABLE_KEYS | {"title", "tables"}, str(path))
    tables = spec.get("tables") or [{k: v for k, v in spec.items() if k in TABLE_KEYS}]
    return {"title": spec.get("title"),
            "tables": [_check_table(t, f"{path}, table {i}") for i, t in enumerate(tables, 1)]}


def load_study(paths: list[Path], by=None, method=None, digits=None, planner=None) -> tuple[dict, Path]:
    """(study, folder its paths are relative to): a study folder's compare.yaml, or one table whose
    entries are the paths given (a folder with no result file of its own: one entry per sub-folder)."""
    spec = paths[0] / STUDY_FILE if paths[0].is_dir() else paths[0]
    if len(paths) == 1 and spec.suffix in (".yaml", ".yml") and (spec.is_file() or not paths[0].is_dir()):
        if by or method or planner or digits is not None:
            raise CompareError("--by, --method, --planner and --digits apply to result paths; a study's compare.yaml "
                               "sets its own tables: edit it instead")
        return read_study(spec), spec.parent
    entries = []
    for path in paths:
        own = not path.is_dir() or any((path / name).is_file() for name in ("results.json", "table1.json"))
        subs = [path] if own else sorted({f.parent for f in result_files(path)})
        entries += [{"label": str(s.relative_to(path) if not own else s.parent if s.is_file() else s),
                     "path": str(s), "method": method, "planner": planner} for s in subs]
    table = {"by": by or "setting", "entries": entries, "digits": 1 if digits is None else digits}
    return {"title": None, "tables": [table]}, Path(".")


def entry_records(entry: dict, base: Path, where: str) -> dict[tuple, dict]:
    """row_key -> record of one entry: its paths' rows (later paths override), filtered."""
    out = {}
    for path in entry.get("paths") or [entry["path"]]:
        for f in result_files(base / path):
            out.update(records(f, entry.get("method"), entry.get("planner")))
    if entry.get("envs"):
        out = {k: r for k, r in out.items() if k[0] in entry["envs"]}
    if entry.get("maps"):
        out = {k: first_maps(r, int(entry["maps"]), where) for k, r in out.items()}
    return out


def _name(entry: dict) -> str:
    """What pairs call an entry: its `name`, or its first path."""
    return str(entry.get("name") or (entry.get("paths") or [entry.get("path")])[0])


def _label(entry: dict) -> str:
    return str(entry.get("label") or _name(entry))


def _describe(key: tuple, rec: dict) -> str:
    return row_name(key) + ("" if not key[1] else f", {actions_name(key, rec)}")


def _rows(table: dict, found: list[dict]) -> list[tuple]:
    """The table's rows: as listed (each must be held by some entry), or every row found,
    deterministic ones first."""
    if table.get("rows"):
        keys = [parse_row(r) for r in table["rows"]]
        missing = [r for r, k in zip(table["rows"], keys) if not any(k in f for f in found)]
        if missing:
            raise CompareError(f"rows {missing}: no entry holds them; check the env names and the entries' paths")
        return keys
    seen = list(dict.fromkeys(k for f in found for k in f))
    return sorted(seen, key=lambda k: k[1])


def _setting_cell(column: str, rec: dict, digits: int) -> str:
    if column == "success":
        return num(rec.get("success_mean"), digits, 100)
    if column == "episodes":
        return str(rec.get("episodes"))
    if column == "length":
        return f"{num(rec.get('mean_length_success'), digits)} / {num(rec.get('mean_optimal_success'), digits)}"
    if column == "command":
        return f"`{short_command(rec)}`"
    return num(rec.get({"spl": "spl", "stall": "stall_rate"}[column]), 2)


def setting_table(table: dict, found: list[dict]) -> list[str]:
    """One row per entry (and per row of it where it holds several)."""
    count, digits = table.get("count"), table.get("digits", 1)
    columns = table.get("columns") or [c for c in COLUMNS if not (count and c == "episodes")]
    keep = set(_rows(table, found)) if table.get("rows") else None
    lines, counts = [], []
    for entry, recs in zip(table["entries"], found):
        chosen = [(k, r) for k, r in recs.items() if keep is None or k in keep]
        for key, rec in chosen:
            label = _label(entry) if len(chosen) == 1 else f"{_label(entry)}, {_describe(key, rec)}"
            counts.append(rec.get("episodes") if count == "episodes" else rec.get("groups") or rec.get("episodes"))
            lines.append(f"| {label} | " + " | ".join(_setting_cell(c, rec, digits) for c in columns) + " |")
    heads = [COLUMNS[c] for c in columns]
    if count and "success" in columns:
        n = "/".join(str(c) for c in sorted(set(counts))) or "?"
        heads[columns.index("success")] = f"success % ({n} {count})"
    head = f"| {table.get('label', 'planner setting')} | " + " | ".join(heads) + " |"
    return [head, "|---" * (len(columns) + 1) + "|", *lines]


def env_table(table: dict, found: list[dict]) -> list[str]:
    """One row per env (actions, split), one column per entry, then the paper's and the episodes."""
    digits, show, paper = table.get("digits", 1), table.get("show") or [], table.get("paper") or []
    heads = [_label(e) for e in table["entries"]]
    heads += [paper_head(paper)] * bool(paper) + ["episodes"] * bool(table.get("episodes"))
    lines = [f"| {table.get('label', 'row')} | actions | " + " | ".join(heads) + " |",
             "|---" * (len(heads) + 2) + "|"]
    for key in _rows(table, found):
        got = [f.get(key) for f in found]
        first = next(r for r in got if r is not None)
        cells = [cell(r, digits, e.get("show", show)) for r, e in zip(got, table["entries"])]
        cells += [paper_cell(key, paper)] * bool(paper) + [str(first.get("episodes"))] * bool(table.get("episodes"))
        lines.append(f"| {row_name(key)} | {actions_name(key, first)} | " + " | ".join(cells) + " |")
    return lines


def pair_lines(table: dict, found: list[dict]) -> list[str]:
    """Per pair and env: episodes that failed under a and succeeded under b (won), and the reverse."""
    by_name = {_name(e): f for e, f in zip(table["entries"], found)}
    labels = {_name(e): _label(e) for e in table["entries"]}
    lines = []
    for pair in table.get("pairs") or []:
        a, b = pair.get("a"), pair.get("b")
        if a not in by_name or b not in by_name:
            raise CompareError(f"pair {a} / {b}: each must name an entry (its `name`, or its first path)")
        for key in [k for k in by_name[a] if k in by_name[b]]:
            x, y = by_name[a][key]["episode_list"], by_name[b][key]["episode_list"]
            if x is None or y is None or [(e["seed"], e["start_index"]) for e in x] != [
                    (e["seed"], e["start_index"]) for e in y]:
                raise CompareError(f"pair {a} / {b}, {row_name(key)}: not the same episodes (pair results.json "
                                   "files of the same maps and starts)")
            won = sum(not p["success"] and q["success"] for p, q in zip(x, y))
            lost = sum(p["success"] and not q["success"] for p, q in zip(x, y))
            label = pair.get("label") or f"{labels[b]} against {labels[a]}"
            env = key[0] + (" stochastic" if key[1] else "")
            lines.append(f"- {env}: {len(x)} episodes, {label}: won {won}, lost {lost}")
    return lines


def command_lines(table: dict, found: list[dict]) -> list[str]:
    """The command of each row of the entries marked `commands`, with its wall minutes."""
    lines = []
    for entry, recs in zip(table["entries"], found):
        if not entry.get("commands"):
            continue
        for key, r in recs.items():
            times = [f"{what} {r[k] / 60:.{d}f} min" for what, k, d in
                     (("train", "train_seconds", 0), ("eval", "eval_seconds", 1)) if r.get(k) is not None]
            lines.append(f"- {_name(entry)}, {row_name(key)}{' stochastic' if key[1] else ''}: `{r.get('command')}`"
                         + (f" ({', '.join(times)})" if times else ""))
    return ["Commands:", "", *lines] if lines else []


def render(study: dict, base: Path) -> str:
    """The markdown of a study: title, then per table its intro, the table, pairs and commands."""
    blocks = [[f"# {study['title']}"]] if study.get("title") else []
    for i, table in enumerate(study["tables"], 1):
        found = [entry_records(e, base, f"table {i}, entry {j}") for j, e in enumerate(table["entries"], 1)]
        if table.get("intro"):
            blocks.append([str(table["intro"]).strip()])
        blocks.append((env_table if table.get("by") == "env" else setting_table)(table, found))
        blocks += [b for b in (pair_lines(table, found), command_lines(table, found)) if b]
    return "\n\n".join("\n".join(b) for b in blocks) + "\n"
