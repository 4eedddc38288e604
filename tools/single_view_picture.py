"""Picture of the depth analysis's perception for docs/images: one Stack demonstration frame's
object cloud from both views' stereo depth (the task `stack`) beside cam0's depth sensor alone
(the task `stack_single_view`), seen from above and from the side, the cup red, the box brown.

    python tools/single_view_picture.py --episode 0 --frame 0 --out docs/images/single_view_clouds.png

It reads the clouds stage's artifacts (data/clouds/<task>/<episode>.zarr).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pipeline.store import atomic_path, read_zarr  # noqa: E402

ROWS = (("stack", "both views, stereo depth (Stack, the default)"),
        ("stack_single_view", "cam0 alone, its depth sensor (stack_single_view)"))
COLOURS = {1: "#d62728", 2: "#8c564b"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episode", type=int, default=0)
    ap.add_argument("--frame", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("docs/images/single_view_clouds.png"))
    args = ap.parse_args()
    ep = f"{args.episode:06d}"
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.2))
    for r, (task, title) in enumerate(ROWS):
        arrays, attrs = read_zarr(Path("data/clouds") / task / f"{ep}.zarr", ["object_cloud", "n_valid"])
        rows = arrays["object_cloud"][args.frame, : int(arrays["n_valid"][args.frame])]
        label = np.rint(rows[:, 3]).astype(int)
        for c, (i, j, name) in enumerate(((0, 1, "from above (x, y)"), (0, 2, "from the side (x, z)"))):
            ax = axes[r, c]
            for k, colour in COLOURS.items():
                pts = rows[label == k]
                ax.scatter(pts[:, i] * 1000, pts[:, j] * 1000, s=2, c=colour)
            ax.set_aspect("equal")
            ax.set_xlabel("x mm")
            ax.set_ylabel(("y" if j == 1 else "z") + " mm")
            cup = int((label == 1).sum())
            ax.set_title(f"{title}\n{name}: {cup} cup points, cameras {attrs['cameras']}", fontsize=8)
    fig.suptitle(f"Stack demonstration {ep}, frame {args.frame}: the object cloud the policy reads", fontsize=10)
    fig.tight_layout()
    with atomic_path(args.out) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    print(args.out)


if __name__ == "__main__":
    main()
