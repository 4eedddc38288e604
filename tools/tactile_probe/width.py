"""One hand-made feature: the band width (extent across the pressure's minor axis), hex vs oct, by normal force."""
import numpy as np
from ocra_train.tactile_pretrain import load_corpus
c = load_corpus("data/tactile_corpus/corpus.zarr")
ff = c["force_field"]; n = ff.shape[0]; s0 = n - 6000
F = np.asarray(ff[s0:], np.float32); y = c["label"][s0:]; tot = c["totals"][s0:]
ys, xs = np.mgrid[0:30, 0:40] * 0.8
def width(p, frac=0.3):
    m = p > frac * p.max()
    w = p * m; W = w.sum()
    cx, cy = (w * xs).sum() / W, (w * ys).sum() / W
    dx, dy = xs - cx, ys - cy
    C = np.array([[(w*dx*dx).sum(), (w*dx*dy).sum()], [(w*dx*dy).sum(), (w*dy*dy).sum()]]) / W
    ev, evec = np.linalg.eigh(C)
    minor = evec[:, 0]
    proj = dx * minor[0] + dy * minor[1]
    return proj[m].max() - proj[m].min() + 0.8
res = {}
for k in (4, 5):
    idx = np.where(y == k)[0]
    wd = np.array([width(F[i, 0]) for i in idx])
    res[k] = (wd, tot[idx, 0])
    print(c["classes"][k], "width pct 5/25/50/75/95", np.percentile(wd, [5, 25, 50, 75, 95]).round(1))
    for lo, hi in ((0.3, 1), (1, 3), (3, 15)):
        mm = (tot[idx, 0] >= lo) & (tot[idx, 0] < hi)
        print(f"   normal {lo}-{hi} N: n={mm.sum()} width median {np.median(wd[mm]):.1f}, 10-90% {np.percentile(wd[mm],[10,90]).round(1)}")
# best threshold accuracy
wh, wo = res[4][0], res[5][0]
ts = np.linspace(5, 25, 401)
acc = [((wh > t).sum() + (wo <= t).sum()) / (len(wh) + len(wo)) for t in ts]
print("width-threshold accuracy (one feature, best threshold on the probe set):", max(acc), ts[int(np.argmax(acc))])
t = ts[int(np.argmax(acc))]
for lo, hi in ((0.3, 0.6), (0.6, 1), (1, 2), (2, 15)):
    mh = (res[4][1] >= lo) & (res[4][1] < hi); mo = (res[5][1] >= lo) & (res[5][1] < hi)
    a_ = ((wh[mh] > t).sum() + (wo[mo] <= t).sum()) / (mh.sum() + mo.sum())
    print(f"  width threshold {t:.2f} mm, normal {lo}-{hi} N: n={mh.sum() + mo.sum()} accuracy {a_:.3f}")
