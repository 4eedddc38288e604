"""MAE pretraining variants (budget, size, continuation), then hex/oct probes on 4 poolings vs the random-init twin."""
import argparse, dataclasses, json, math, time
import numpy as np, torch
from ocra_train.tactile_pretrain import load_corpus, encoder_inputs, logistic_probe
from ocra_policy.models.tactile_vit import TactileViT
ap = argparse.ArgumentParser()
ap.add_argument("--depth", type=int, default=12); ap.add_argument("--dim", type=int, default=192); ap.add_argument("--heads", type=int, default=3)
ap.add_argument("--images", type=int, default=24000); ap.add_argument("--lr", type=float, default=1.5e-3); ap.add_argument("--init", default="none")
ap.add_argument("--norm-pix", action="store_true"); ap.add_argument("--six", action="store_true"); ap.add_argument("--tag", default="x")
a = ap.parse_args()
torch.set_num_threads(2); torch.manual_seed(0)
c = load_corpus("data/tactile_corpus/corpus.zarr"); n = c["force_field"].shape[0]; s0 = n - 6000
X = encoder_inputs(c["force_field"], 0.8, 64, 0, s0)
base = TactileViT.from_pretrained("models/tactile_encoder").config
cfg = dataclasses.replace(base, depth=a.depth, embed_dim=a.dim, num_heads=a.heads, norm_pix_loss=a.norm_pix)
torch.manual_seed(0); model = TactileViT(cfg)
if a.init == "committed":
    model.load_state_dict(TactileViT.from_pretrained("models/tactile_encoder").state_dict())
decay = [q for nm, q in model.named_parameters() if q.ndim > 1 and "token" not in nm]
nod = [q for nm, q in model.named_parameters() if not (q.ndim > 1 and "token" not in nm)]
opt = torch.optim.AdamW([{"params": decay, "weight_decay": 0.05}, {"params": nod, "weight_decay": 0.0}], lr=a.lr, betas=(0.9, 0.95))
total = math.ceil(a.images / 64); warm = max(1, int(0.05 * total)); t0 = time.time(); losses = []
model.train()
for step in range(total):
    g = torch.Generator().manual_seed(7_000_003 + step)
    idx = torch.randint(0, s0, (64,), generator=g); clean = X[idx].float()
    x = clean + 0.02 * torch.randn(clean.shape, generator=g)
    lr = a.lr * (step + 1) / warm if step < warm else a.lr * 0.5 * (1 + math.cos(math.pi * (step - warm) / max(1, total - warm)))
    for grp in opt.param_groups: grp["lr"] = lr
    loss, _, _ = model.mae_loss(x, generator=g, target=clean)
    opt.zero_grad(); loss.backward(); torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0); opt.step(); losses.append(float(loss))
t_pre = time.time() - t0
print(f"[{a.tag}] {sum(p.numel() for nm, p in model.named_parameters() if not nm.startswith(('decoder', 'mask')))} params, {total} steps, "
      f"{a.images} images in {t_pre:.0f} s ({a.images / max(t_pre, 1e-9):.0f}/s); loss {np.mean(losses[:max(1,total//10)]):.4f} -> {np.mean(losses[-max(1,total//10):]):.4f}", flush=True)
lab = torch.from_numpy(c["label"][s0:].astype(np.int64)); ntr = 4000
Xp = encoder_inputs(c["force_field"], 0.8, 64, s0, n).float()
sel = np.arange(6000) if a.six else np.where(np.isin(lab.numpy(), [4, 5]))[0]
torch.manual_seed(0); scratch = TactileViT(cfg)
res = {"tag": a.tag, "args": vars(a), "pretrain_s": t_pre, "loss_last": float(np.mean(losses[-max(1, total // 10):]))}
for name, m in (("pretrained", model), ("scratch", scratch)):
    m.eval()
    with torch.no_grad():
        t = torch.cat([m.tokens(Xp[sel[i:i + 250]]) for i in range(0, len(sel), 250)])
    B, N, D = t.shape; gsz = int(N ** 0.5); grid = t.reshape(B, gsz, gsz, D).permute(0, 3, 1, 2)
    pools = {"mean": t.mean(1), "max": t.amax(1), "mean+max": torch.cat([t.mean(1), t.amax(1)], 1),
             "grid4x4": torch.nn.functional.adaptive_avg_pool2d(grid, 4).flatten(1)}
    y = lab[sel]; tr = torch.from_numpy(sel < ntr); ho = torch.isin(y, torch.tensor([4, 5]))
    for k, f in pools.items():
        acc = logistic_probe(f[tr & ho], y[tr & ho], f[~tr & ho], y[~tr & ho], l2=1e-4)
        res[f"hexoct_{k}_{name}"] = acc
        line = f"[{a.tag}] {name:10s} {k:9s} hex/oct {acc:.3f}"
        if a.six and k in ("mean", "mean+max"):
            res[f"six_{k}_{name}"] = s6 = logistic_probe(f[tr], y[tr], f[~tr], y[~tr], l2=1e-4)
            line += f"  six-class {s6:.3f}"
        print(line, flush=True)
json.dump(res, open(f"/tmp/pd/pt_{a.tag}.json", "w"), indent=1)
