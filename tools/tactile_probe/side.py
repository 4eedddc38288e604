"""Can touch tell Texture Sort's side where the policy chooses it? A logistic probe on the
frozen tactile features of tools/decision_check.py's decision windows (the object still, the
demonstrated chunk then moving it > 6 mm in x), trained on the train split's episodes and
scored on the val split's, all windows and first picks alone.

    python tools/tactile_probe/side.py --models /work/exp/<run>/train   # reads <models>/ours

Features: the ViT's tokens pooled by their mean and by the 4 x 4 grid (pool_tokens), and the
pads' force totals; the label: which way the demonstrated chunk moves the prism.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tools/, for decision_check

from decision_check import decision_windows, episode_kinds  # noqa: E402


def side_features(policy, batch, rows) -> dict[str, torch.Tensor]:
    from ocra_policy.models.tactile_encoder import prepare_force_fields
    from ocra_policy.models.tactile_vit import TOKEN_POOLINGS, pool_tokens
    from ocra_policy.observation import TACTILE

    enc = policy.tactile_encoder
    fields = batch[TACTILE][torch.from_numpy(rows)][:, -1].float()  # the latest step: (n, pads, 3, h, w)
    x, summary = prepare_force_fields(fields, policy.config.tactile_cell_mm, enc.vit.config, imprint=True)
    totals, spreads = summary[..., :3], summary[..., 3:]
    with torch.no_grad():
        tokens = enc.vit.eval().tokens(x.flatten(0, 1))
    out = {p: pool_tokens(tokens, p).reshape(len(rows), -1) for p in TOKEN_POOLINGS}
    out["totals"] = totals.reshape(len(rows), -1)
    out["imprint"] = spreads.reshape(len(rows), -1)  # the pads' imprint spreads (pad_summary)
    return out


def main() -> None:
    from ocra_policy.load import load_policy
    from ocra_policy.weights import EMA_NAME
    from ocra_train.tactile_pretrain import logistic_probe

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", default="texture_sort")
    ap.add_argument("--models", default="models/{task}/train")
    a = ap.parse_args()
    torch.set_num_threads(2)
    policy = load_policy(f"{a.models.format(task=a.task)}/ours", EMA_NAME)
    kinds = episode_kinds(a.task)
    splits = {}
    for split in ("train", "val"):
        batch, rows, episode, shown_dx = decision_windows(a.task, policy.config, split, 2.0, 6.0)
        first = torch.tensor(["first" in kinds(int(episode[r])) for r in rows])
        side = torch.from_numpy((shown_dx[rows] > 0).astype(np.int64))
        splits[split] = (side_features(policy, batch, rows), side, first)
        print(f"{split}: {len(rows)} decision windows ({int(first.sum())} first picks) "
              f"in {len(set(episode[rows]))} episodes")
    (ftr, ytr, first_tr), (fte, yte, first_te) = splits["train"], splits["val"]
    for name in ftr:
        for l2 in (1e-3, 1e-2, 1e-1):
            every = logistic_probe(ftr[name], ytr, fte[name], yte, l2=l2)
            firsts = logistic_probe(ftr[name][first_tr], ytr[first_tr], fte[name][first_te], yte[first_te], l2=l2)
            print(f"{name:6s} l2 {l2:g}: held-out windows {every:.2f}, held-out first picks {firsts:.2f}")


if __name__ == "__main__":
    main()
