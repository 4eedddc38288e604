"""The 4x4-grid and mean+max probes' hex/oct test accuracy by normal force (needs feats.py's /tmp/pd files)."""
import numpy as np, torch
from ocra_train.tactile_pretrain import _standardise
torch.set_num_threads(2)
L = np.load("/tmp/pd/labels.npz"); y = torch.from_numpy(L["y"].astype(np.int64)); fn = L["fn"]; ntr = 4000
ho = np.isin(L["y"], [4, 5]); tr = np.arange(6000) < ntr
def fit_predict(ftr, ytr, fte, l2=1e-4, iters=200):
    ftr, fte = _standardise(ftr, fte); yb = (ytr == 5).float()
    w = torch.zeros(ftr.shape[1], requires_grad=True); b = torch.zeros(1, requires_grad=True)
    opt = torch.optim.LBFGS([w, b], max_iter=iters, line_search_fn="strong_wolfe")
    def closure():
        opt.zero_grad(); loss = torch.nn.functional.binary_cross_entropy_with_logits(ftr @ w + b, yb) + l2 * (w * w).sum(); loss.backward(); return loss
    opt.step(closure)
    return ((fte @ w + b) > 0).long() + 4
for name in ("pretrained", "scratch"):
    t = torch.from_numpy(np.load(f"/tmp/pd/tok_committed_{name}.npz")["tokens"].astype(np.float32))
    grid = torch.nn.functional.adaptive_avg_pool2d(t.reshape(-1, 8, 8, t.shape[-1]).permute(0, 3, 1, 2), 4).flatten(1)
    for pname, f in (("grid4x4", grid), ("mean+max", torch.cat([t.mean(1), t.amax(1)], 1))):
        pred = fit_predict(f[tr & ho], y[tr & ho], f[~tr & ho]).numpy(); yt = L["y"][~tr & ho]; ft = fn[~tr & ho]
        line = f"{name:10s} {pname:9s} all {np.mean(pred == yt):.3f}"
        for lo, hi in ((0.3, 0.6), (0.6, 15.1)):
            m = (ft >= lo) & (ft < hi); line += f"  {lo}-{hi:g} N (n={m.sum()}) {np.mean(pred[m] == yt[m]):.3f}"
        print(line, flush=True)
