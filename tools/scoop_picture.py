"""Picture of one Scoop demonstration for docs/images: cam0 at four moments (standing, behind
the ball half a second before it enters the bowl, the ball on the base, lifted) and, from the
truth, the ball's height above the plate and whether it is in the bowl, beside the bowl's tip.

    python tools/scoop_picture.py --episode 0 --out docs/images/scoop_episode.png   # after dvc repro
"""

from __future__ import annotations

import numpy as np
from picture import episode_parser, moments_row, plt, read_raw_episode, save_png

from sim.tasks import scoop


def main() -> None:
    args = episode_parser(__doc__, "scoop", 0, "docs/images/scoop_episode.png").parse_args()
    meta, video, poses = read_raw_episode(args.raw, args.episode)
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
    moments_row(fig, video, moments, fps)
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
    save_png(fig, args.out, dpi=80)


if __name__ == "__main__":
    main()
