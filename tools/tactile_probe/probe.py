"""Hex-vs-oct (and 6-class) linear probes on saved features, several poolings, l2 chosen on a train-split validation."""
import sys, json
import numpy as np, torch
from ocra_train.tactile_pretrain import logistic_probe
torch.set_num_threads(2)
tag = sys.argv[1] if len(sys.argv) > 1 else "committed"
L = np.load("/tmp/pd/labels.npz"); y = torch.from_numpy(L["y"].astype(np.int64)); ntr = 4000
def pools(d):
    t = torch.from_numpy(d["tokens"].astype(np.float32))  # (N, 64, D)
    B, N, D = t.shape; g = int(N ** 0.5)
    grid = t.reshape(B, g, g, D).permute(0, 3, 1, 2)
    out = {"mean": t.mean(1), "max": t.amax(1), "mean+max": torch.cat([t.mean(1), t.amax(1)], 1),
           "grid2x2": torch.nn.functional.adaptive_avg_pool2d(grid, 2).flatten(1),
           "grid4x4": torch.nn.functional.adaptive_avg_pool2d(grid, 4).flatten(1)}
    for k in (3, 6, 9):
        out[f"block{k}_mean"] = torch.from_numpy(d[f"mid{k}"].astype(np.float32))
    return out
def probe(f, y, mask_tr, mask_te, l2s=(1e-4, 1e-3, 1e-2, 1e-1)):
    ftr, ytr, fte, yte = f[:ntr][mask_tr], y[:ntr][mask_tr], f[ntr:][mask_te], y[ntr:][mask_te]
    nv = len(ftr) // 5  # last fifth of the train part picks l2
    best = max(l2s, key=lambda l2: logistic_probe(ftr[:-nv], ytr[:-nv], ftr[-nv:], ytr[-nv:], l2=l2))
    return logistic_probe(ftr, ytr, fte, yte, l2=1e-3), logistic_probe(ftr, ytr, fte, yte, l2=best), best
ho = torch.tensor([4, 5]); mtr, mte = torch.isin(y[:ntr], ho), torch.isin(y[ntr:], ho)
res = {}
for name in ("pretrained", "scratch"):
    P = pools(np.load(f"/tmp/pd/tok_{tag}_{name}.npz"))
    for k, f in P.items():
        a0, a1, l2 = probe(f, y, mtr, mte)
        s0, s1, sl2 = probe(f, y, torch.ones(ntr, dtype=bool), torch.ones(len(y) - ntr, dtype=bool)) if k in ("mean", "grid2x2", "mean+max") else (None, None, None)
        res[f"{name}/{k}"] = dict(hexoct_l2_1e3=a0, hexoct_l2_val=a1, l2=l2, six_l2_1e3=s0, six_l2_val=s1)
        print(f"{name:10s} {k:12s} dim {f.shape[1]:5d}  hex/oct {a0:.3f} (l2 1e-3)  {a1:.3f} (l2 {l2:g} by val)"
              + (f"   six-class {s0:.3f} / {s1:.3f}" if s0 is not None else ""), flush=True)
json.dump(res, open(f"/tmp/pd/probe_{tag}.json", "w"), indent=1)
