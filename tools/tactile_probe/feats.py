"""Token features of the 6000 probe samples (pretrained + random-init twin), saved for probe sweeps."""
import dataclasses, sys, time
import numpy as np, torch
from ocra_train.tactile_pretrain import load_corpus, encoder_inputs
from ocra_policy.models.tactile_vit import TactileViT
torch.set_num_threads(2)
model_dir = sys.argv[1] if len(sys.argv) > 1 else "models/tactile_encoder"
tag = sys.argv[2] if len(sys.argv) > 2 else "committed"
c = load_corpus("data/tactile_corpus/corpus.zarr")
n = c["force_field"].shape[0]; s0 = n - 6000
X = encoder_inputs(c["force_field"], c["cell_mm"], 64, s0, n).float()
pre = TactileViT.from_pretrained(model_dir).eval()
torch.manual_seed(0)
scr = TactileViT(dataclasses.replace(pre.config)).eval()
for name, m in (("pretrained", pre), ("scratch", scr)):
    t0 = time.time()
    toks, mids = [], {3: [], 6: [], 9: []}
    with torch.no_grad():
        for i in range(0, 6000, 250):
            t = m.embed(X[i:i+250])
            for j, blk in enumerate(m.blocks):
                t = blk(t)
                if j + 1 in mids:
                    mids[j + 1].append(t.mean(1))
            toks.append(m.norm(t).half())
    np.savez(f"/tmp/pd/tok_{tag}_{name}.npz", tokens=torch.cat(toks).numpy(),
             **{f"mid{k}": torch.cat(v).numpy() for k, v in mids.items()})
    print(name, time.time() - t0, "s")
np.savez("/tmp/pd/labels.npz", y=c["label"][s0:], fn=c["totals"][s0:, 0], X=X.numpy().astype(np.float16))
