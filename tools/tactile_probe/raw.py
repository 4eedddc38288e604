"""Upper bounds from the raw encoder inputs: linear probes on pixels and a few hand-made shape moments."""
import numpy as np, torch
from ocra_train.tactile_pretrain import logistic_probe
torch.set_num_threads(2)
L = np.load("/tmp/pd/labels.npz"); y = torch.from_numpy(L["y"].astype(np.int64)); X = torch.from_numpy(L["X"].astype(np.float32)); ntr = 4000
ho = torch.tensor([4, 5]); mtr, mte = torch.isin(y[:ntr], ho), torch.isin(y[ntr:], ho)
def run(name, f, l2s=(1e-5, 1e-4, 1e-3, 1e-2)):
    ftr, ytr, fte, yte = f[:ntr][mtr], y[:ntr][mtr], f[ntr:][mte], y[ntr:][mte]
    nv = len(ftr) // 5
    best = max(l2s, key=lambda l2: logistic_probe(ftr[:-nv], ytr[:-nv], ftr[-nv:], ytr[-nv:], l2=l2, iters=200))
    print(f"{name:40s} dim {f.shape[1]:6d} hex/oct test {logistic_probe(ftr, ytr, fte, yte, l2=best, iters=200):.3f} (l2 {best:g})", flush=True)
p = X[:, 0]
pn = p / p.flatten(1).amax(1)[:, None, None]
# shape moments: second moments of the contact mask and of pressure, area, peak-normalised profile stats
ys, xs = torch.meshgrid(torch.arange(64.), torch.arange(64.), indexing="ij")
feats = []
for thr in (0.1, 0.3, 0.5):
    m = (pn > thr).float(); A = m.sum((1, 2))
    cx, cy = (m * xs).sum((1, 2)) / A, (m * ys).sum((1, 2)) / A
    dx, dy = xs - cx[:, None, None], ys - cy[:, None, None]
    sxx, syy, sxy = (m * dx * dx).sum((1, 2)) / A, (m * dy * dy).sum((1, 2)) / A, (m * dx * dy).sum((1, 2)) / A
    tr, det = sxx + syy, sxx * syy - sxy ** 2
    lmin = tr / 2 - torch.sqrt((tr / 2) ** 2 - det).clamp_min(0)
    feats += [A, torch.sqrt(lmin), torch.sqrt(tr / 2 + torch.sqrt((tr / 2) ** 2 - det).clamp_min(0))]
run("9 moments of the contact mask", torch.stack(feats, 1))

ds = lambda a: torch.nn.functional.avg_pool2d(a[:, None], 4).flatten(1)
run("raw normal channel, 16x16", ds(p), l2s=(1e-3,))
run("normal channel / its peak, 16x16", ds(pn), l2s=(1e-3,))
