"""Picture of one Pour demonstration for docs/images: cam0 at four moments (standing, the
spout over the cup, the pour's steepest tilt, the end: set back and let go) and, from the truth, the pot's
tilt beside the water still in the pot and in the cup (the judge's counts, replayed).

    python tools/pour_picture.py --episode 1 --out docs/images/pour_episode.png   # after dvc repro
"""

from __future__ import annotations

import numpy as np
from picture import episode_parser, moments_row, plt, read_raw_episode, save_png

from sim.demo_judge import judge_demonstration
from sim.tasks import pour


def main() -> None:
    args = episode_parser(__doc__, "pour", 1, "docs/images/pour_episode.png").parse_args()
    meta, video, poses = read_raw_episode(args.raw, args.episode)
    fps = meta["fps"]
    tilt = np.degrees(np.arccos(np.clip(poses[:, 0, 2, 2], -1, 1)))
    # the water is no scene object, so the truth has none of it: replay the episode's physics
    # (the simulate stage's seed) and read the judge's counts, one per frame
    judged = judge_demonstration("pour", args.episode, int(meta["seed"]), keep_log=True)
    water = np.array([(s[1], s[2]) for s in judged["log_extra"]["water"]], float)
    t = np.arange(len(poses)) / fps
    steepest = int(np.argmax(tilt))
    tipping = np.flatnonzero(tilt > 5.0)
    over = int(tipping[0]) if len(tipping) else steepest
    moments = [(0, "standing"), (over, "the spout over the cup"), (steepest, "the steepest tilt"),
               (len(t) - 1, "set back, let go")]
    fig = plt.figure(figsize=(13, 5.6))
    moments_row(fig, video, moments, fps)
    a = fig.add_subplot(2, 1, 2)
    a.plot(t, tilt, "k-", lw=1.5, label="pot tilt (deg)")
    a.set_ylabel("tilt (deg)")
    a.set_xlabel("time (s)")
    b = a.twinx()
    n = len(water)
    b.plot(t[:n], water[:, 0], "tab:brown", lw=2, label="spheres in the pot")
    b.plot(t[:n], water[:, 1], "tab:blue", lw=2, label="spheres in the cup")
    b.set_ylabel(f"spheres (of {pour.N_WATER})")
    b.set_ylim(0, pour.N_WATER + 2)
    lines = a.get_legend_handles_labels()[0] + b.get_legend_handles_labels()[0]
    a.legend(lines, [ln.get_label() for ln in lines], loc="center right", fontsize=8)
    fig.suptitle(f"Pour demonstration {args.episode} (seed {meta['seed']}): {judged['outcome']}, "
                 f"{judged['reason']}")
    save_png(fig, args.out, dpi=80)


if __name__ == "__main__":
    main()
