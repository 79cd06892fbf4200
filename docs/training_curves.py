"""Plot a training run's curves from its CSVLogger metrics.csv: NLL, entropy against β, λ1 and the
discriminator (accuracy, D(real), D(fake)).

    python docs/training_curves.py [runs/local/adaptformer/version_N/metrics.csv | RUN_DIR] [--out docs/training_curves.png]

With a folder, the newest metrics.csv under it is used. β is read from the run's hparams.yaml when present
(or --beta). Step-level columns (``*_step``) are plotted against the trainer's step, validation columns
against the same axis where they were logged.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path


def find_csv(path: Path) -> Path:
    if path.is_file():
        return path
    found = sorted(path.rglob("metrics.csv"), key=lambda p: p.stat().st_mtime)
    if not found:
        raise SystemExit(f"training_curves: no metrics.csv under {path}; pass a CSVLogger run folder or file")
    return found[-1]


def read_columns(path: Path) -> dict[str, list[tuple[float, float]]]:
    """column -> [(step, value)] for the rows where the column has a value."""
    cols: dict[str, list[tuple[float, float]]] = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            step = float(row.get("step") or "nan")
            for key, value in row.items():
                if key in ("step", "epoch") or value in ("", None):
                    continue
                try:
                    v = float(value)
                except ValueError:
                    continue
                if math.isfinite(v):
                    cols.setdefault(key, []).append((step, v))
    return cols


def read_beta(csv_path: Path) -> float | None:
    hp = csv_path.parent / "hparams.yaml"
    if not hp.is_file():
        return None
    try:
        import yaml

        data = yaml.safe_load(hp.read_text()) or {}
        ent = (data.get("plugins") or {}).get("entropy")
        if isinstance(ent, dict) and "beta" in ent:
            return float(ent["beta"])
        if ent not in (None, False):
            return 1.0  # the entropy plug-in's default
    except Exception:
        return None
    return None


def pick(cols, *names):
    for n in names:
        if n in cols:
            return n, cols[n]
    return None, []


def main(argv=None) -> Path:
    ap = argparse.ArgumentParser(description="Plot nll, entropy vs beta, lambda1 and discriminator curves.")
    ap.add_argument("metrics", nargs="?", default="runs/local", help="metrics.csv or a run folder")
    ap.add_argument("--out", default=str(Path(__file__).with_name("training_curves.png")))
    ap.add_argument("--beta", type=float, default=None, help="entropy bound beta (default: from hparams.yaml)")
    args = ap.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = find_csv(Path(args.metrics))
    cols = read_columns(path)
    if not cols:
        raise SystemExit(f"training_curves: {path} has no numeric metrics")
    beta = args.beta if args.beta is not None else read_beta(path)

    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    ax = axes[0, 0]
    for label, names in (("train NLL", ("train/nll_step", "train/nll_epoch")), ("val NLL", ("val/nll",)),
                         ("train state NLL", ("train/state_nll_step",))):
        _, pts = pick(cols, *names)
        if pts:
            ax.plot(*zip(*pts), label=label, marker="." if len(pts) < 30 else None)
    ax.set_title("negative log-likelihood (masked steps)")
    ax.set_xlabel("step"), ax.legend()

    ax = axes[0, 1]
    for label, names in (("train H(π)", ("train/entropy_step", "train/entropy_epoch")), ("val H(π)", ("val/entropy",))):
        _, pts = pick(cols, *names)
        if pts:
            ax.plot(*zip(*pts), label=label, marker="." if len(pts) < 30 else None)
    if beta is not None:
        ax.axhline(beta, color="k", ls="--", lw=1, label=f"β = {beta:g}")
    ax.set_title("policy entropy against the bound β")
    ax.set_xlabel("step"), ax.legend()

    ax = axes[1, 0]
    _, pts = pick(cols, "train/lambda1_step", "train/lambda1_epoch")
    if pts:
        ax.plot(*zip(*pts), color="tab:purple", label="λ1", marker="." if len(pts) < 30 else None)
        ax.legend()
    else:
        ax.text(0.5, 0.5, "entropy plug-in off: no λ1", ha="center", va="center", transform=ax.transAxes)
    ax.set_title("Lagrange multiplier λ1 (rises while H < β)")
    ax.set_xlabel("step")

    ax = axes[1, 1]
    any_disc = False
    for label, names in (("accuracy", ("train/d_accuracy_step", "train/d_accuracy_epoch")),
                         ("D(real)", ("train/d_real_step", "train/d_real_epoch")),
                         ("D(fake)", ("train/d_fake_step", "train/d_fake_epoch"))):
        _, pts = pick(cols, *names)
        if pts:
            any_disc = True
            ax.plot(*zip(*pts), label=label, marker="." if len(pts) < 30 else None)
    if any_disc:
        ax.axhline(0.5, color="grey", ls=":", lw=1)
        ax.set_ylim(-0.02, 1.02)
        ax.legend()
    else:
        ax.text(0.5, 0.5, "discriminator plug-in off", ha="center", va="center", transform=ax.transAxes)
    ax.set_title("state discriminator")
    ax.set_xlabel("step")

    fig.suptitle(f"training curves: {path}", fontsize=9)
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    tmp.replace(out)  # never a half-written PNG
    plt.close(fig)
    print(f"wrote {out} from {path} ({sum(len(v) for v in cols.values())} values)")
    return out


if __name__ == "__main__":
    main(sys.argv[1:])
