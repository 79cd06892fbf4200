"""The row cache of `adaptformer benchmark`: one JSON file per finished (row, method, setting) under
``<work>/rows/<table>/``, set aside as ``<key>@<tag>`` when the row is evaluated with other settings
or from other configs (and brought back when asked for again), and the tables already written under
``--out``, merged so that rerunning some rows never drops the others."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from adaptformer.evaluation.benchmark.jobs import (OWN_PLANNER, TRAINING_SETTINGS, BenchmarkError, Job, effective_training,
                                                   training_settings, valid_methods, valid_rows)

def read_json(path: Path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None



# ------------------------------------------------------------------ row cache
def settings_tag(settings: dict) -> str:
    """Short hash of a row's evaluation settings (names the copy of a row set aside)."""
    return hashlib.sha1(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()[:8]


def _row_tag(settings, configs: str | None) -> str:
    """The tag of a row set aside: its settings' hash, and the digest of the configs it was trained from."""
    return f"{settings_tag(settings)}-{configs}" if configs else settings_tag(settings)


def is_row(entry, settings: dict, configs: str) -> bool:
    """entry is a finished row with these settings, trained from configs of this digest (a row from
    before rows recorded the digest is taken as it is)."""
    return isinstance(entry, dict) and entry.get("settings") == settings and entry.get("configs", configs) == configs


def row_paths(work: Path, job: Job, tag: str = "") -> tuple[Path, Path]:
    """The job's row file and episodes folder under work (``<key>@<tag>``: a copy set aside)."""
    name = f"{job.key}@{tag}" if tag else job.key
    return Path(work) / "rows" / job.table / f"{name}.json", Path(work) / "eval" / job.table / name


def _move(src: Path, dst: Path) -> None:
    import shutil

    if not src.exists():
        return
    if dst.is_dir():
        shutil.rmtree(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    src.replace(dst)


def set_aside(work: Path, job: Job, new: dict, configs: str) -> None:
    """Move the job's cached row and its episodes to ``<key>@<tag>`` (the tag of the settings it was
    evaluated with and the configs' digest it was trained from) unless they are the ``new`` settings
    and digest (--force redoes those in place), so evaluating the row otherwise does not overwrite
    them. The tables merge only ``<key>.json``, the row's most recent settings; asking for the
    set-aside settings again brings that row back (cached_row)."""
    row_file, eval_dir = row_paths(work, job)
    entry = read_json(row_file)
    if not isinstance(entry, dict) or is_row(entry, new, configs):
        return
    tag = _row_tag(entry.get("settings"), entry.get("configs"))
    aside_file, aside_dir = row_paths(work, job, tag)
    _move(eval_dir, aside_dir)
    _move(row_file, aside_file)  # last: an interrupted move leaves the row where it is found


def drop_aside(work: Path, job: Job, settings: dict, configs: str) -> None:
    """Remove the copy of the job's row set aside with these settings and configs (about to be evaluated anew)."""
    import shutil

    aside_file, aside_dir = row_paths(work, job, _row_tag(settings, configs))
    aside_file.unlink(missing_ok=True)
    shutil.rmtree(aside_dir, ignore_errors=True)


def find_row(work: Path, job: Job, want: dict, configs: str) -> tuple[dict | None, str | None]:
    """The job's finished entry evaluated with settings ``want`` from a training of configs with this
    digest, and the tag it is kept under ("": the current row; else a copy set aside), or (None, None).
    Moves nothing."""
    # the last tag: a row set aside before rows recorded the configs' digest
    for tag in ("", _row_tag(want, configs), _row_tag(want, None)):
        entry = read_json(row_paths(work, job, tag)[0])
        if is_row(entry, want, configs):
            return entry, tag
    return None, None


def cached_row(work: Path, job: Job, want: dict, configs: str) -> dict | None:
    """The job's finished entry evaluated with settings ``want`` from a training of configs with this
    digest: the current row, or one set aside by an evaluation with other settings or configs
    (swapped back in as the current row); None when neither."""
    entry, tag = find_row(work, job, want, configs)
    if not tag:
        return entry
    row_file, eval_dir = row_paths(work, job)
    aside_file, aside_dir = row_paths(work, job, tag)
    set_aside(work, job, want, configs)
    _move(aside_dir, eval_dir)
    _move(aside_file, row_file)
    return entry


def is_entry(e) -> bool:
    """e is a table row (a dict naming its env, method and setting), not a damaged or foreign entry."""
    return isinstance(e, dict) and {"env", "method", "stochastic"} <= set(e)


def written_row(out, job: Job, want: dict, configs: str, seed: int) -> dict | None:
    """The job's entry in the table already written under out (e.g. the committed results/), where it
    was evaluated with settings ``want`` from a training of configs with this digest and this training
    seed: a fresh work folder resumes from the rows a study committed as they arrived."""
    if out is None:
        return None
    key = job_id(job, seed)
    for e in read_output_rows(job.table, Path(out)):
        if (is_entry(e) and entry_id(e) == key
                and e.get("configs") == configs and is_row(e, want, configs)):
            return e
    return None


def _shown(key: str, value) -> str:
    if key == "overrides":
        return " ".join(value) or "none"
    if key == "profile":
        return value or "none"
    return "the config's" if value is None else str(value)


def replaced_rows(table: str, jobs: list[Job], settings: dict, out, seed_of) -> list[str]:
    """The rows of the table written under out that this run's rows replace with a differently
    trained model (other --override, --epochs, --val-maps or --profile, as they reach the fit: an override equal to
    the configs' value or --epochs equal to the config's count is no difference; the merged table keeps one row per row,
    method, planner and training seed), each described in a few words; [] when none. seed_of(job):
    the training seed of a job's training."""
    if out is None:
        return []
    want = training_settings(settings)
    specs = {job_id(j, seed_of(j.train)): j.train for j in jobs}
    found, memo = [], {}

    def effective(have: dict, spec) -> dict:  # reads the row config and overlay once per spec and settings
        key = (spec, json.dumps(have, sort_keys=True, default=str))
        if key not in memo:
            memo[key] = effective_training(have, spec)
        return memo[key]

    for e in read_output_rows(table, Path(out)):
        if not is_entry(e) or entry_id(e) not in specs:
            continue
        have = training_settings(e.get("settings"))
        spec = specs[entry_id(e)]
        eff_have, eff_want = effective(have, spec), effective(want, spec)
        if eff_have != eff_want:
            diff = ", ".join(f"{k.replace('_', ' ')} {_shown(k, have[k])} (this run: {_shown(k, want[k])})"
                             for k in TRAINING_SETTINGS if eff_have[k] != eff_want[k])
            found.append(f"{e['env']} {e['method']} ({e.get('planner', OWN_PLANNER)} planner, seed "
                         f"{e.get('train_seed', 0)}; trained with {diff})")
    return found


def job_id(job: Job, seed: int) -> tuple:
    """The entry_id of the row a job writes, its training having run with this seed."""
    return (job.env, job.method, bool(job.stochastic), job.train.demos, job.planner, seed)


def entry_id(e: dict) -> tuple:
    # rows written before training seeds were an option are the row config's plain training (seed 0)
    return (e["env"], e["method"], bool(e["stochastic"]), e.get("demos"), e.get("planner", OWN_PLANNER),
            e.get("train_seed", 0))


def table_order(table: str, e: dict) -> tuple:
    methods = valid_methods(table)
    m = methods.index(e["method"]) if e["method"] in methods else len(methods)
    if table == "demos":
        return e.get("demos") or 0, m, e.get("train_seed", 0)
    rows = valid_rows(table)
    r = rows.index(e["env"]) if e["env"] in rows else len(rows)
    order = ("paper", "extended", OWN_PLANNER)
    planner = e.get("planner", OWN_PLANNER)
    return (bool(e["stochastic"]), r, order.index(planner) if planner in order else len(order), m,
            e.get("train_seed", 0))


OUTPUT_JSON = {"1": "table1.json", "2": "table2.json", "demos": "demos_vs_success.json"}


def read_output_rows(table: str, out: Path) -> list[dict]:
    """The rows of the table already written under out ([] when there is none). A file there that is
    not such a table is a BenchmarkError: writing the table would lose the rows it holds."""
    path = Path(out) / OUTPUT_JSON[table]
    if not path.exists():
        return []
    try:
        payload = json.loads(path.read_text())
        problem = None if isinstance(payload, dict) and isinstance(payload.get("rows"), list) else "no list of rows"
    except (OSError, ValueError) as e:
        problem = str(e).splitlines()[0] if str(e) else type(e).__name__
    if problem:
        raise BenchmarkError(
            f"{path} is not a readable table ({problem}) and writing the new one would lose its rows: "
            f"restore it (git checkout -- {path}) or move it away, or write elsewhere with --out"
        )
    return payload["rows"]


def _same_run(a: dict, b: dict) -> bool:
    """a and b are copies of one row (the same training and evaluation), whatever their paths say."""
    keys = ("train_seconds", "eval_seconds", "success_mean", "settings", "configs")
    return all(a.get(k) == b.get(k) for k in keys)


def run_settings(settings) -> dict:
    """A row's settings less those that follow from its planner (the preset's text, the defaults)."""
    return {k: v for k, v in (settings or {}).items() if k not in ("planner_preset", "planner_defaults")}


def current_digest(e: dict, profile: Path | None) -> str | None:
    """The digest of the configs' text a row of e's row config and method is trained from now (with
    this profile), or None where the row or method is not one of the benchmark's."""
    from adaptformer.evaluation.benchmark.jobs import DEMOS_ROW, ROW_CONFIG, TrainSpec

    config = ROW_CONFIG.get(DEMOS_ROW if e.get("demos") else e["env"])
    if config is None:
        return None
    try:
        return TrainSpec(config, e["method"], profile=profile).digest()
    except BenchmarkError:  # an overlay that is not there (a method of another version)
        return None


def with_cached_rows(table: str, entries: list[dict], work: Path, out: Path | None = None,
                     kept: list[str] | None = None, settings: dict | None = None,
                     profile: Path | None = None) -> list[dict]:
    """This run's entries, then the rows of the table already written under out that they do not
    replace, then every other finished row of the table cached under work that neither has (rows run
    by earlier invocations, e.g. with other --rows), in table order: the written table is the union of
    what was run, each entry carrying its own command and settings, and rerunning some rows never drops
    the others. With ``settings`` (this run's ``eval_settings``), a row cached under work joins only if
    it was run with the same settings (--override, --planner, --profile, --episodes, ...) and trained
    from the configs' text as it is now (with ``profile``, the run's --profile file): a table written for
    one setting does not list the rows its work folder holds of another, nor rows of an edited config or
    profile. A written row is
    replaced only by a row of this run: a row cached under work that this run did not ask for never
    overwrites the written one (e.g. a seed half retrained in that work folder); each such row is
    described in kept, when given."""
    have = {entry_id(e) for e in entries}
    files = sorted(f for f in (Path(work) / "rows" / table).glob("*.json") if "@" not in f.name)
    cached = [read_json(f) for f in files]  # <key>@<tag>.json: rows set aside (other settings)
    written = read_output_rows(table, Path(out)) if out is not None else []
    written_by_id: dict[tuple, dict] = {}
    for e in filter(is_entry, written):
        written_by_id.setdefault(entry_id(e), e)
    merged = list(entries) + [e for i, e in written_by_id.items() if i not in have]
    seen = have | set(written_by_id)
    digests: dict[tuple, str | None] = {}  # (demos?, row, method) -> the digest now: its files read once

    def trained_otherwise(e: dict) -> bool:  # run with other settings, or from other configs' text than now
        if run_settings(e.get("settings")) != run_settings(settings):
            return True
        key = (bool(e.get("demos")), e["env"], e["method"])
        if key not in digests:
            digests[key] = current_digest(e, profile)
        return bool(e.get("configs")) and digests[key] is not None and e["configs"] != digests[key]

    for e in filter(is_entry, cached):
        if settings is not None and trained_otherwise(e):
            continue
        i = entry_id(e)
        if i in written_by_id and i not in have and kept is not None and not _same_run(written_by_id[i], e):
            kept.append(f"{e['env']} {e['method']} ({e.get('planner', OWN_PLANNER)} planner, seed "
                        f"{e.get('train_seed', 0)})")
        if i not in seen:
            seen.add(i)
            merged.append(e)
    return sorted(merged, key=lambda e: table_order(table, e))
