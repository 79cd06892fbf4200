"""Reports: JSON + markdown table written atomically, and GIFs of recorded episodes."""

from __future__ import annotations

import functools
import json
import os
import subprocess
import tempfile
from pathlib import Path

from adaptformer.evaluation.metrics import fmt, summarize


def _umask_mode() -> int:
    """0666 less the process umask: the mode open() gives a new file (mkstemp's own is 0600)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_text(path, text: str) -> None:
    """Write text to a temp file in the same folder, fsync, then rename over path (mode as the umask
    gives a new file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, _umask_mode())
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with _suppress():
            os.unlink(tmp)
        raise


class _suppress:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return True


def _row_summary(v) -> tuple[dict, list]:
    if isinstance(v, dict):
        return v, []
    return summarize(v), [r.to_dict() for r in v]


def markdown_table(summaries: dict[str, dict]) -> str:
    head = ("| row | episodes | success % (mean ± std over groups) | SPL | successful length / BFS optimum "
            "| stall rate |\n|---|---|---|---|---|---|\n")
    lines = []
    for name, s in summaries.items():
        if not s.get("episodes"):
            lines.append(f"| {name} | 0 | - | - | - | - |")
            continue
        lines.append(
            f"| {name} | {s['episodes']} | {fmt(s['success_mean'], True)} ± {fmt(s['success_std'], True)} "
            f"| {fmt(s['spl'])} | {fmt(s['mean_length_success'])} / {fmt(s['mean_optimal_success'])} "
            f"| {fmt(s['stall_rate'])} |"
        )
    failed = {name: s["optimal_failed"] for name, s in summaries.items() if s.get("optimal_failed")}
    note = "".join(f"\n{name}: the shortest-path search failed on {n} episode(s); SPL and length / optimum "
                   "leave them out (results.json: optimal_error)\n" for name, n in failed.items())
    return head + "\n".join(lines) + "\n" + note


def write_report(results: dict, out_dir, meta: dict | None = None) -> dict[str, Path]:
    """results: row name -> list[EpisodeResult] (or an already computed summary dict).

    Writes ``results.json`` (summaries, per-episode records, meta) and ``results.md`` (the table),
    each atomically. Returns their paths.
    """
    out = Path(out_dir)
    summaries, episodes = {}, {}
    for name, v in results.items():
        summaries[name], episodes[name] = _row_summary(v)
    payload = {"meta": meta or {}, "summaries": summaries, "episodes": episodes}
    paths = {"json": out / "results.json", "markdown": out / "results.md"}
    atomic_write_text(paths["json"], json.dumps(payload, indent=2, default=json_default) + "\n")
    atomic_write_text(paths["markdown"], markdown_table(summaries))
    return paths


@functools.cache
def code_version() -> str:
    """The code this process runs, for the results, rows and trainings it writes: the commit of the
    git checkout adaptformer is imported from (8 hex digits, "+dirty" where its adaptformer/,
    plugins/ or configs/ differ from that commit), else "adaptformer <version>" (an installed
    copy). Asked once per process."""
    import adaptformer

    root = Path(adaptformer.__file__).resolve().parent.parent

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=20)
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    top, head = git("rev-parse", "--show-toplevel"), git("rev-parse", "--short=8", "HEAD")
    if top and head and Path(top).resolve() == root:
        dirty = git("status", "--porcelain", "--", "adaptformer", "plugins", "configs")
        return head + ("+dirty" if dirty else "")
    return f"adaptformer {adaptformer.__version__}"


def json_default(o):
    """``json.dumps``'s ``default``: numpy scalars and arrays as Python numbers and lists, paths as strings."""
    try:
        import numpy as np

        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
    except ImportError:
        pass
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")




def save_gif(frames, path, fps: int = 4) -> Path:
    """Frames (list of (H, W, 3) uint8) -> animated GIF, written atomically."""
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(f) for f in frames]
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".gif", dir=path.parent)
    os.fchmod(fd, _umask_mode())
    os.close(fd)
    try:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                       duration=int(1000 / fps), loop=0)
        os.replace(tmp, path)
    except BaseException:
        with _suppress():
            os.unlink(tmp)
        raise
    return path
