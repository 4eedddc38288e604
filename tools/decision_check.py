"""Does a trained policy pick the demonstrated side where the choice is made? Offline, on a
task's dataset: the windows where the object has not yet moved sideways in its observed state
(under ``--still-mm`` in x over the observation steps) and the demonstrated chunk then moves it
more than ``--moves-mm`` in x. Per episode, the fraction of those windows whose predicted
chunk moves the same way.

    python tools/decision_check.py --task texture_sort --variant ours --variant ours_wo_tactile

Texture Sort's side is chosen there (docs/status.md, Texture Sort): near chance on the held-out
first-pick demonstrations while the policy read only the ViT's pooled tokens (0.60-0.68), and
0.92 since it reads the pads' imprint too (stop 43). It reads models/<task>/train/<variant>/ (EMA weights)
and data/dataset/<task>.zarr, and prints one line per variant and split.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch


def decision_agreement(task: str, variant: str, split: str, still_mm: float, moves_mm: float,
                       models: str = "models/{task}/train") -> dict[int, tuple]:
    from ocra_policy.load import load_policy
    from ocra_policy.weights import EMA_NAME

    policy = load_policy(f"{models.format(task=task)}/{variant}", EMA_NAME)
    c = policy.config
    batch, rows, episode, shown_dx = decision_windows(task, c, split, still_mm, moves_mm)
    if len(rows) == 0:
        return {}
    inputs = {k: v[torch.from_numpy(rows)].numpy() for k, v in batch.items() if k in c.input_keys}
    predicted_dx = policy.predict(inputs, seed=0)[:, :, 0].sum(1)
    agree: dict[int, list[bool]] = {}
    for j, r in enumerate(rows):
        agree.setdefault(int(episode[r]), []).append(bool(np.sign(predicted_dx[j]) == np.sign(shown_dx[r])))
    return {e: (float(np.mean(v)), len(v)) for e, v in sorted(agree.items())}


def decision_windows(task: str, c, split: str, still_mm: float, moves_mm: float):
    """(the split's windows as one batch, the decision rows, each window's episode, each
    window's demonstrated x motion over the executed actions)."""
    from ocra_policy.observation import ACTION, STATE
    from ocra_train.windows import PolicyDataset

    keys = list(dict.fromkeys([*c.input_keys, STATE, ACTION]))
    ds = PolicyDataset(f"data/dataset/{task}.zarr", split, keys, c.horizon, c.n_obs_steps, c.n_action_steps)
    episode = np.searchsorted(ds.episode_ends, ds.windows[:, 0].numpy(), side="right")
    batch = ds.batch(torch.arange(len(ds)))
    state = batch[STATE].numpy()
    start = c.n_obs_steps - 1
    shown_dx = batch[ACTION][:, start:start + c.n_action_steps, 0].numpy().sum(1)
    still = np.abs(state[:, -1, 0] - state[:, 0, 0]) < still_mm / 1000
    rows = np.flatnonzero(still & (np.abs(shown_dx) > moves_mm / 1000))
    return batch, rows, episode, shown_dx


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", required=True)
    ap.add_argument("--variant", action="append", required=True)
    ap.add_argument("--still-mm", type=float, default=2.0)
    ap.add_argument("--moves-mm", type=float, default=6.0)
    ap.add_argument("--models", default="models/{task}/train",
                    help="the folder of the variants' run folders (a val experiment's, say)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    kinds = episode_kinds(a.task)
    for variant in a.variant:
        for split in ("train", "val"):
            res = decision_agreement(a.task, variant, split, a.still_mm, a.moves_mm, a.models)
            means = {"all": [f for f, _ in res.values()]}
            for e, (f, _) in res.items():  # the world's episode kinds, e.g. Texture Sort's "hex/first"
                for kind in kinds(e):
                    means.setdefault(kind, []).append(f)
            print(variant, split, "mean over episodes:",
                  ", ".join(f"{k} {np.mean(v):.2f} ({len(v)})" for k, v in means.items()) or "-")
            print("  episode: agreement (windows)", ", ".join(f"{e}: {f:.2f} ({n})" for e, (f, n) in res.items()))


def episode_kinds(task: str):
    """Episode n -> the kinds its world gives it: a world with VARIANTS (sim/tasks/<world>.py,
    episode n is VARIANTS[n % len]) gives "hex/first" and its parts "hex" and "first"."""
    import importlib

    from pipeline.tasks import load_tasks

    world = importlib.import_module(f"sim.tasks.{load_tasks()[task].world_name(task)}")
    names = getattr(world, "VARIANTS", ())
    if not names:
        return lambda n: ()
    return lambda n: (names[n % len(names)], *names[n % len(names)].split("/"))


if __name__ == "__main__":
    main()
