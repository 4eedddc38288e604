"""Picture of one Scoop demonstration for docs/images: cam0 at four moments (standing, behind
the ball half a second before it enters the bowl, the ball on the base, lifted) and, from the
truth, the ball's height above the plate and whether it is in the bowl, beside the bowl's tip.

    python tools/scoop_picture.py --episode 0 --out docs/images/scoop_episode.png   # after dvc repro
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pipeline.formats import TRUTH_DIR, TRUTH_FILE, episode_id  # noqa: E402
from pipeline.store import atomic_path, read_zarr  # noqa: E402
from pipeline.video import read_video  # noqa: E402
from sim.tasks import scoop  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episode", type=int, default=0)
    ap.add_argument("--raw", type=Path, default=Path("data/raw/scoop"))
    ap.add_argument("--out", type=Path, default=Path("docs/images/scoop_episode.png"))
    args = ap.parse_args()
    ep = args.raw / "episodes" / episode_id(args.episode)
    meta = json.loads((ep / "meta.json").read_text())
    video = read_video(ep / "cam0.mp4")
    arrays, _ = read_zarr(ep / TRUTH_DIR / TRUTH_FILE, ["object_poses"])
    poses = arrays["object_poses"]
    fps = meta["fps"]
    # the ball's bottom above the plate's top, and whether it lies in the bowl (the judge's figures)
    plate_top = poses[0, 2, 2, 3] + scoop.PLATE_HALF_HEIGHT
    height = poses[:, 1, 2, 3] - scoop.BALL_RADIUS - plate_top
    inside = np.array([scoop.ball_in_bowl(p[0], p[1][:3, 3]) for p in poses])
    tip = np.degrees(np.arcsin(np.clip(poses[:, 0, 2, 1], -1, 1)))  # the bowl's open side (body +y), up
    t = np.arange(len(poses)) / fps
    first_in = int(np.flatnonzero(inside)[0]) if inside.any() else len(t) // 2
    lifted = np.flatnonzero(inside & (height > scoop.LIFT_MIN_M))
    moments = [(0, "standing"), (max(first_in - int(fps) // 2, 0), "behind the ball"),
               (first_in, "the ball on the base"), (int(lifted[-1]) if len(lifted) else len(t) - 1, "lifted")]
    fig = plt.figure(figsize=(13, 5.6))
    for k, (i, title) in enumerate(moments):
        a = fig.add_subplot(2, 4, k + 1)
        a.imshow(video[i])
        a.set_title(f"{title} ({t[i]:.1f} s)", fontsize=9)
        a.axis("off")
    a = fig.add_subplot(2, 1, 2)
    a.plot(t, height * 100, "r-", lw=2, label="ball bottom above the plate (cm)")
    a.fill_between(t, 0, 12, where=inside, color="tab:orange", alpha=0.15, label="ball in the bowl")
    a.axhline(scoop.LIFT_MIN_M * 100, color="k", ls=":", lw=1, label=f"{scoop.LIFT_MIN_M * 100:.0f} cm")
    a.plot(t, tip, "b-", lw=1, label="bowl's open side up (deg)")
    a.set_xlabel("time (s)")
    a.set_ylim(-3, 13)
    a.legend(loc="upper left", fontsize=8)
    fig.suptitle(f"Scoop demonstration {args.episode} (seed {meta['seed']}): "
                 f"{'success' if meta['extra'].get('demo_success') else 'failure'}")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(args.out) as tmp_png:
        fig.savefig(tmp_png, dpi=80, format="png")
    print(args.out)


if __name__ == "__main__":
    main()
