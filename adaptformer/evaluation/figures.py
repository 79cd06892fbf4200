"""Figures written atomically (a PNG appears whole or not at all): Figure 3 of the benchmark and the
helper every figure is saved with."""

from __future__ import annotations

from pathlib import Path

from adaptformer.evaluation import paper

def plot_demos(entries: list[dict], path: Path, row: str) -> None:
    """Figure 3: success against the number of demonstrations, one line per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for m in dict.fromkeys(e["method"] for e in entries):
        pts = sorted((e["demos"], e["success_mean"], e["success_std"]) for e in entries if e["method"] == m)
        x, y, s = (np.array(v, dtype=float) for v in zip(*pts))
        ax.plot(x, 100 * y, marker="o", label=paper.METHOD_LABELS[m])
        ax.fill_between(x, 100 * np.clip(y - s, 0, 1), 100 * np.clip(y + s, 0, 1), alpha=0.2)
    ax.set_xscale("log")
    ticks = sorted({e["demos"] for e in entries})
    ax.set_xticks(ticks, [str(t) for t in ticks])  # the run counts themselves, not 2x10^2 labels
    ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
    ax.set_xlabel("training demonstrations")
    ax.set_ylabel(f"success on {row} (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_fig(fig, path)
    plt.close(fig)


def save_fig(fig, path: Path) -> None:
    import os
    import tempfile

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    from adaptformer.evaluation.report import _umask_mode

    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent)
    os.fchmod(fd, _umask_mode())
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=120)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
