"""Does the linear probe gain from more labelled training samples? The probe's own 4000 held-out
samples plus the first K of the pretraining part (their labels only; a linear probe trains on the
images the encoder was pretrained on, as MAE's ImageNet probe does), scored on the same 2000
held-out test samples as the stage. Pooling: mean and the 4 x 4 grid; l2 1e-4 and 1e-3.

    python tools/tactile_probe/more_train.py --extra 16000

(~15 min on 2 cores: 22,000 images through 2 encoders, then 24 probes)
"""
import argparse
import dataclasses

import numpy as np
import torch

from ocra_policy.models.tactile_vit import TactileViT, pool_tokens
from ocra_train.tactile_pretrain import encoder_inputs, frozen_tokens, load_corpus, logistic_probe

ap = argparse.ArgumentParser()
ap.add_argument("--extra", type=int, default=16000)
ap.add_argument("--encoder", default="models/tactile_encoder")
a = ap.parse_args()
torch.set_num_threads(2)
c = load_corpus("data/tactile_corpus/corpus.zarr")
n, K = c["force_field"].shape[0], a.extra
s0 = n - 6000
X = torch.cat([encoder_inputs(c["force_field"], c["cell_mm"], 64, 0, K),
               encoder_inputs(c["force_field"], c["cell_mm"], 64, s0, n)])
y = torch.from_numpy(np.concatenate([c["label"][:K], c["label"][s0:]]))
hexoct = torch.tensor([c["classes"].index("hex"), c["classes"].index("oct")])
test = torch.arange(K + 4000, K + 6000)
pre = TactileViT.from_pretrained(a.encoder).eval()
torch.manual_seed(0)
for name, model in (("pretrained", pre), ("scratch", TactileViT(dataclasses.replace(pre.config)).eval())):
    tokens = frozen_tokens(model, X.float())
    for pooling in ("mean", "grid4"):
        f = pool_tokens(tokens, pooling)
        for extra in sorted({0, K // 2, K}):
            train = torch.cat([torch.arange(K, K + 4000), torch.arange(extra)])
            for l2 in (1e-4, 1e-3):
                six = logistic_probe(f[train], y[train], f[test], y[test], l2=l2)
                mtr, mte = torch.isin(y[train], hexoct), torch.isin(y[test], hexoct)
                ho = logistic_probe(f[train][mtr], y[train][mtr], f[test][mte], y[test][mte], l2=l2)
                print(f"{name:10s} {pooling:5s} train {len(train):5d} l2 {l2:g}: "
                      f"six classes {six:.3f}, hex vs oct {ho:.3f}", flush=True)
