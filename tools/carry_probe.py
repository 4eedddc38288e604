"""Does a trained policy predict the demonstrations' travel across the table? Offline, on a
dataset's held-out episodes: for every window, the demonstration's and the prediction's
horizontal travel over the executed steps (relative actions summed; absolute ones from the
current pose). Over the windows where the demonstration travels more than --min-travel-m,
prints the median predicted/true ratio and the direction cosine (docs/status.md, Pour).

    python tools/carry_probe.py models/pour/train/ours --task pour
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from ocra_policy.load import load_policy
from ocra_policy.observation import ACTION, STATE
from ocra_policy.weights import EMA_NAME
from ocra_train.windows import PolicyDataset
from pipeline.tasks import dataset_path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="a finished training run's folder (models/<task>/train/<variant>)")
    ap.add_argument("--task", required=True)
    ap.add_argument("--dataset", type=Path, default=None, help="default: the task's dataset")
    ap.add_argument("--min-travel-m", type=float, default=0.02)
    args = ap.parse_args()
    policy = load_policy(args.run, EMA_NAME)
    c = policy.config
    ds = PolicyDataset(args.dataset or dataset_path(args.task), "val", [*c.input_keys, ACTION], c.horizon,
                       c.n_obs_steps, c.n_action_steps)
    start, true_xy, pred_xy = c.n_obs_steps - 1, [], []
    for i, rows in enumerate(torch.arange(len(ds)).split(64)):
        batch = ds.batch(rows)
        true = batch.pop(ACTION)[:, start : start + c.n_action_steps].numpy()
        now = batch[STATE][:, -1, :2].numpy()
        pred = policy.predict({k: v.numpy() for k, v in batch.items()}, seed=i)
        if c.action_mode == "absolute":
            true_xy.append(true[:, -1, :2] - now), pred_xy.append(pred[:, -1, :2] - now)
        else:
            true_xy.append(true[..., :2].sum(1)), pred_xy.append(pred[..., :2].sum(1))
    t, p = np.concatenate(true_xy), np.concatenate(pred_xy)
    nt, n_p = np.linalg.norm(t, axis=1), np.linalg.norm(p, axis=1)
    moving = nt > args.min_travel_m
    cos = (t[moving] * p[moving]).sum(1) / np.maximum(nt[moving] * n_p[moving], 1e-9)
    print(f"{args.run}: {moving.sum()} of {len(t)} held-out windows travel > {args.min_travel_m * 1000:.0f} mm "
          f"(median {1000 * np.median(nt[moving]):.1f} mm); predicted/true travel median "
          f"{np.median(n_p[moving] / nt[moving]):.2f}, direction cosine median {np.median(cos):.2f}")


if __name__ == "__main__":
    main()
