"""Upper bound: a small supervised CNN, hex vs oct, trained on the pretraining part's hex/oct samples,
scored on the probe's 2000 test samples (the same ones the linear probe is scored on)."""
import time
import numpy as np, torch
from torch import nn
from ocra_train.tactile_pretrain import load_corpus, encoder_inputs
torch.set_num_threads(2); torch.manual_seed(0)
c = load_corpus("data/tactile_corpus/corpus.zarr"); n = c["force_field"].shape[0]; s0 = n - 6000
lab = c["label"]; tr_idx = np.where(np.isin(lab[:s0], [4, 5]))[0]
te_idx = s0 + 4000 + np.where(np.isin(lab[s0 + 4000:], [4, 5]))[0]
ff = c["force_field"]
F = np.asarray(ff[:s0], np.float16)
Xtr = encoder_inputs(F[tr_idx], 0.8, 64).float(); ytr = torch.from_numpy((lab[tr_idx] == 5).astype(np.int64))
Xte = encoder_inputs(np.asarray(ff[s0 + 4000:], np.float16)[te_idx - s0 - 4000], 0.8, 64).float(); yte = torch.from_numpy((lab[te_idx] == 5).astype(np.int64))
print("train", len(ytr), "test", len(yte))
net = nn.Sequential(nn.Conv2d(3, 16, 5, 2, 2), nn.GELU(), nn.Conv2d(16, 32, 3, 2, 1), nn.GELU(), nn.Conv2d(32, 64, 3, 2, 1), nn.GELU(),
                    nn.Conv2d(64, 64, 3, 1, 1), nn.GELU(), nn.AdaptiveMaxPool2d(1), nn.Flatten(), nn.Linear(64, 2))
opt = torch.optim.AdamW(net.parameters(), 2e-3, weight_decay=1e-4)
t0 = time.time()
for ep in range(4):
    perm = torch.randperm(len(ytr))
    for i in range(0, len(perm), 128):
        b = perm[i:i + 128]; x = Xtr[b]
        loss = nn.functional.cross_entropy(net(x), ytr[b]); opt.zero_grad(); loss.backward(); opt.step()
    with torch.no_grad():
        acc = float((net(Xte).argmax(1) == yte).float().mean())
    print(f"epoch {ep + 1}: loss {float(loss):.3f} test acc {acc:.3f}  ({time.time() - t0:.0f} s)", flush=True)
