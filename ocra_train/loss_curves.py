"""A run's loss curves: loss.csv for DVC plots and loss.png, written atomically."""

from __future__ import annotations

from pathlib import Path

from pipeline import store


def write_loss_csv(path: Path, train_loss: list, val_loss: list) -> None:
    """step,train_loss,val_loss (val_loss empty where it was not computed), for DVC plots."""
    val = dict((int(s), v) for s, v in val_loss)
    lines = ["step,train_loss,val_loss", *(f"{int(s)},{v:.6g},{'' if int(s) not in val else f'{val[int(s)]:.6g}'}"
                                           for s, v in train_loss)]
    with store.atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")


def plot_losses(path: Path, curves: dict[str, tuple[list, list]], title: str) -> None:
    """Train (lines) and validation (markers) diffusion loss per variant, log scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    for i, (name, (tr, va)) in enumerate(curves.items()):
        if tr:
            ax.plot(*zip(*tr), color=f"C{i}", label=f"{name} train")
        if va:
            ax.plot(*zip(*va), "o--", color=f"C{i}", ms=4, label=f"{name} val (EMA)")
    ax.set(xlabel="step", ylabel="diffusion loss", yscale="log", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with store.atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
