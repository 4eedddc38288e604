"""Picture of one Sweep demonstration for docs/images: cam0's first and last frames and the
block's and the broom head's paths seen from above, with the intended direction.

    python tools/sweep_picture.py --seed 2000 --out docs/images/sweep_episode.png
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

from picture import plt, read_episode, save_png

from sim.demos import generate_episode
from sim.tasks.sweep import HEAD_CENTRE


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=2000)
    ap.add_argument("--out", type=Path, default=Path("docs/images/sweep_episode.png"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        res = generate_episode("sweep", 0, args.seed, tmp)
        _, video, poses = read_episode(Path(tmp) / "episodes" / res["episode"])
    phi = res["extra"]["push_dir_rad"]
    head = poses[:, 0, :3, :3] @ HEAD_CENTRE + poses[:, 0, :3, 3]
    block = poses[:, 1, :3, 3]
    fig, ax = plt.subplots(1, 3, figsize=(12, 4.2))
    for a, frame, title in ((ax[0], video[0], "cam0, first frame"), (ax[1], video[-1], "cam0, last frame")):
        a.imshow(frame)
        a.set_title(title)
        a.axis("off")
    ax[2].plot(block[:, 0] * 100, block[:, 1] * 100, "r-", lw=2, label="block")
    ax[2].plot(head[:, 0] * 100, head[:, 1] * 100, "k-", lw=1, label="broom head")
    b0 = block[0, :2] * 100
    L = res["extra"]["push_m"] * 100
    ax[2].annotate("", xy=(b0[0] + L * math.cos(phi), b0[1] + L * math.sin(phi)), xytext=b0,
                   arrowprops={"arrowstyle": "->", "color": "tab:blue", "lw": 1.5})
    ax[2].plot([], [], color="tab:blue", label=f"intended ({L:.0f} cm)")
    out = res["outcome"]
    ax[2].set_title(f"from above: moved {out['moved_m'] * 100:.0f} cm, {out['angle_deg']:.0f} deg off")
    ax[2].set_xlabel("x (cm)")
    ax[2].set_ylabel("y (cm, away from the cameras)")
    ax[2].set_aspect("equal")
    ax[2].legend(loc="best", fontsize=8)
    fig.suptitle(f"Sweep demonstration, seed {args.seed}")
    save_png(fig, args.out, dpi=90)


if __name__ == "__main__":
    main()
