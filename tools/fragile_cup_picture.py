"""Picture of Fragile Cup test trials for docs/images: cam0 frames of one trial of Ours, and the
grip force of a trial of each variant (the policy's target, the command, what the pads or the
gripper measured) against the crush force.

    python tools/fragile_cup_picture.py --trial 0 --out docs/images/fragile_cup_trials.png

It reads the evaluate stage's trial videos and traces (reports/evaluate/fragile_cup/<variant>/).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pipeline.store import atomic_path  # noqa: E402
from pipeline.video import read_video  # noqa: E402
from sim.tasks.fragile_cup import CRUSH_N  # noqa: E402

REPORTS = Path("reports/evaluate/fragile_cup")
TITLES = {"ours": "Ours", "ours_wo_tactile": "Ours w/o tactile"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trial", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("docs/images/fragile_cup_trials.png"))
    args = ap.parse_args()
    name = f"trial_{args.trial:02d}"
    video = read_video(REPORTS / "ours" / f"{name}.mp4")
    picks = np.linspace(0, len(video) - 1, 5).round().astype(int)
    fig = plt.figure(figsize=(12, 5.6))
    grid = fig.add_gridspec(2, 10, height_ratios=[1, 1.15])
    for k, i in enumerate(picks):
        ax = fig.add_subplot(grid[0, 2 * k:2 * k + 2])
        ax.imshow(video[i][:, : video.shape[2] // 2])  # cam0, the left half of the trial video
        ax.set_title(f"Ours, step {i}", fontsize=9)
        ax.axis("off")
    for k, variant in enumerate(TITLES):
        trace = np.load(REPORTS / variant / f"{name}.trace.npz", allow_pickle=True)
        trials = json.loads((REPORTS / variant / "trials.json").read_text())
        verdict = trials[args.trial]
        t = trace["t_s"] - trace["t_s"][0]
        ax = fig.add_subplot(grid[1, 5 * k:5 * k + 5])
        ax.plot(t, trace["grip_target_n"], label="policy's force")
        ax.plot(t, trace["grip_command_n"], label="command")
        fed = "the pads (tactile)" if verdict["grip_feedback"] == "tactile" else "the gripper's own reading"
        ax.plot(t, np.mean(trace["measured_normal_n"], axis=1), label=f"measured: {fed}")
        ax.axhline(CRUSH_N, color="red", ls="--", label=f"crush ({CRUSH_N:g} N, one pad)")
        ax.set_ylim(0, CRUSH_N * 1.6)
        ax.set_xlabel("s after the grasp")
        ax.set_ylabel("N")
        ax.set_title(f"{TITLES[variant]}, seed {verdict['seed']}: {verdict['outcome']}, peak "
                     f"{verdict['grip']['peak_n']:.1f} N", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    with atomic_path(args.out) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
