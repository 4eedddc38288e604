"""docs/images/randomised_rigs.png: the first frame of a few demonstrations recorded with
`simulate.randomise` (the `stack_randomised` task), both cameras side by side, each titled with
its own rig's baseline and the angle between its optical axes (meta.json's extra.randomised).

    python tools/randomised_picture.py [--raw data/raw/stack_randomised] [--episodes 4]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from picture import plt, save_png

from pipeline.formats import episode_id
from pipeline.video import read_video


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--raw", type=Path, default=Path("data/raw/stack_randomised"))
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--out", type=Path, default=Path("docs/images/randomised_rigs.png"))
    args = ap.parse_args()
    fig = plt.figure(figsize=(2.2 * args.episodes, 4.6))
    for k in range(args.episodes):
        ep = args.raw / "episodes" / episode_id(k)
        rig = json.loads((ep / "meta.json").read_text())["extra"]["randomised"]["rig"]
        for row, cam in enumerate(("cam0", "cam1")):
            a = fig.add_subplot(2, args.episodes, row * args.episodes + k + 1)
            a.imshow(read_video(ep / f"{cam}.mp4")[0])
            a.axis("off")
            if row == 0:
                a.set_title(f"{ep.name}: {100 * rig['baseline_m']:.0f} cm, {rig['convergence_deg']:.0f} deg",
                            fontsize=9)
    save_png(fig, args.out, dpi=90)


if __name__ == "__main__":
    main()
