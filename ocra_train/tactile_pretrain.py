"""MAE pretraining of the ViT tactile encoder on the tactile corpus, and the frozen-feature probe.

    model, stats = pretrain(params, corpus, out_dir, checkpoint_dir)
    metrics = probe_report(model, params, corpus)

Data: the corpus' force fields (data/tactile_corpus/corpus.zarr `pretrain_force_field`),
turned into encoder inputs by `tactile_input` (64x64, 3 channels, kPa / 20). The last
`probe_train + probe_test` samples are never seen by pretraining: the probe trains on the first
part and is scored on the second.

Training: AdamW (betas 0.9/0.95), linear warm-up then cosine decay, mask ratio 0.75, additive
noise on the encoder's input as augmentation (the clean input is the reconstruction target). Step k draws its batch and its masks from a Generator seeded by
(seed, k), so a run resumed from a checkpoint (every `checkpoint_every` steps: model + optimiser
state as safetensors, step in state.json) continues exactly as an uninterrupted one.

Probe (frozen features, pretrained vs. the same architecture at random init): multinomial
logistic regression for the contact class (6 classes; and hex vs oct alone), ridge regression
for the total normal force; features standardised on the probe's train part. Two poolings of
the patch tokens: `mean` (what the policy reads: `TactileViT.forward`) and `grid4` (the 8x8
token grid average-pooled to 4x4 cells and concatenated, 16 D features, metrics keys
`probe_*_grid4_*`): a band's width is where on the pad the contact ends, which the mean of
layer-normalised tokens mostly averages away (docs/tactile.md, "Reading shape").
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np
import torch

from ocra_train.checkpoint import load_optimizer_state, save_optimizer_state
from ocra_policy.models.tactile_vit import TOKEN_POOLINGS, TactileViT, TactileViTConfig, pool_tokens, tactile_input

PROBE_POOLINGS = TOKEN_POOLINGS  # each probed; the headline keys are the mean's, which the policy reads by default
GRID_L2 = 1e-4  # 16 D features: chosen on a validation fifth of the probe's train part (docs/tactile.md)


def load_corpus(path: str | Path) -> dict:
    from pipeline.store import open_zarr

    g = open_zarr(path)
    return {
        "force_field": g["pretrain_force_field"],  # lazy: read in blocks
        "label": g["pretrain_label"][...].astype(np.int64),
        "totals": g["pretrain_totals"][...],
        "cell_mm": float(g.attrs.get("cell_mm", 0.8)),
        "classes": list(g.attrs.get("classes", [])),
    }


def encoder_inputs(ff_array, cell_mm: float, size: int, start: int = 0, stop: int | None = None,
                   block: int = 2048) -> torch.Tensor:
    """float16 (N, 3, size, size) encoder inputs of corpus samples start..stop."""
    stop = ff_array.shape[0] if stop is None else stop
    out = torch.empty((stop - start, 3, size, size), dtype=torch.float16)
    for i in range(start, stop, block):
        j = min(stop, i + block)
        out[i - start : j - start] = tactile_input(np.asarray(ff_array[i:j], np.float32), cell_mm=cell_mm, size=size).half()
    return out


def vit_config(p) -> TactileViTConfig:
    return TactileViTConfig(image_size=p.image_size, patch_size=p.patch_size, embed_dim=p.embed_dim, depth=p.depth,
                            num_heads=p.num_heads, decoder_dim=p.decoder_dim, decoder_depth=p.decoder_depth,
                            mask_ratio=p.mask_ratio, norm_pix_loss=p.norm_pix_loss)


def _lr(step: int, total: int, p) -> float:
    warm = max(1, int(total * p.warmup_frac))
    if step < warm:
        return p.lr * (step + 1) / warm
    return p.lr * 0.5 * (1 + math.cos(math.pi * (step - warm) / max(1, total - warm)))


def _save_ckpt(d: Path, model: TactileViT, opt: torch.optim.Optimizer, state: dict) -> None:
    from pipeline.store import atomic_path

    with atomic_path(d) as tmp:
        model.save_pretrained(tmp)
        meta = save_optimizer_state(opt, tmp)
        (tmp / "state.json").write_text(json.dumps({**state, "optimizer": meta}, indent=2) + "\n")


def _load_ckpt(d: Path, key: str, model: TactileViT, opt: torch.optim.Optimizer) -> dict | None:
    try:
        state = json.loads((d / "state.json").read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if state.get("key") != key or "optimizer" not in state:  # another run's, or an older layout
        return None
    model.load_state_dict(TactileViT.from_pretrained(d).state_dict())
    load_optimizer_state(opt, d, state.pop("optimizer"))
    return state


def pretrain(p, corpus_path: str | Path, checkpoint_dir: str | Path | None = None, key: str = "",
             stop_after: int | None = None) -> tuple[TactileViT, dict]:
    """MAE-pretrain on the corpus (all but the probe samples); returns (model, stats).

    stop_after: end after this many steps of the schedule (a time limit; resume continues)."""
    from pipeline.progress import progress_bar

    torch.set_num_threads(p.threads)
    torch.manual_seed(p.seed)
    c = load_corpus(corpus_path)
    n_total = c["force_field"].shape[0]
    n_train = n_total - p.probe_train - p.probe_test
    if n_train < p.batch_size:
        raise ValueError(f"corpus has {n_total} samples: too few for pretraining + probe ({p.probe_train}+{p.probe_test})")
    X = encoder_inputs(c["force_field"], c["cell_mm"], p.image_size, 0, n_train)
    model = TactileViT(vit_config(p))
    decay = [q for n, q in model.named_parameters() if q.ndim > 1 and "token" not in n]
    no_decay = [q for n, q in model.named_parameters() if not (q.ndim > 1 and "token" not in n)]
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": p.weight_decay}, {"params": no_decay, "weight_decay": 0.0}],
                            lr=p.lr, betas=(0.9, 0.95))
    total = max(1, math.ceil(p.images / p.batch_size))
    ckpt = Path(checkpoint_dir) if checkpoint_dir else None
    state = _load_ckpt(ckpt, key, model, opt) if ckpt else None
    start = state["step"] if state else 0
    losses: list[float] = list(state.get("losses", [])) if state else []
    # the throughput of every step timed so far, resumed ones included: a run resumed from a
    # finished checkpoint reports the run that took the steps (older checkpoints: None)
    timed_steps, timed_s = (int(state.get("timed_steps", 0)), float(state.get("timed_s", 0.0))) if state else (0, 0.0)
    model.train()
    with progress_bar("tactile MAE pretraining", total=total) as advance:
        advance(start)
        for step in range(start, total if stop_after is None else min(total, stop_after)):
            t0 = time.perf_counter()
            g = torch.Generator().manual_seed(p.seed * 1_000_003 + step)
            idx = torch.randint(0, n_train, (p.batch_size,), generator=g)
            clean = X[idx].float()
            x = clean + p.noise_std * torch.randn(clean.shape, generator=g) if p.noise_std > 0 else clean
            for grp in opt.param_groups:
                grp["lr"] = _lr(step, total, p)
            loss, _, _ = model.mae_loss(x, generator=g, target=clean)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            losses.append(float(loss.detach()))
            if step - start >= 2:  # skip warm-up steps when timing
                timed_steps += 1
                timed_s += time.perf_counter() - t0
            advance()
            if ckpt and ((step + 1) % p.checkpoint_every == 0 or step + 1 == total):
                _save_ckpt(ckpt, model, opt, {"key": key, "step": step + 1, "losses": losses,
                                              "timed_steps": timed_steps, "timed_s": timed_s})
    ips = p.batch_size * timed_steps / timed_s if timed_s > 0 else None
    k = max(1, len(losses) // 10)
    stats = {"images_per_s": ips, "steps": total, "images": total * p.batch_size,
             "loss_first": float(np.mean(losses[:k])) if losses else None,
             "loss_last": float(np.mean(losses[-k:])) if losses else None,
             "encoder_params": model.num_parameters()}
    return model.eval(), stats


# ----------------------------------------------------------------------------- probe


def _standardise(tr: torch.Tensor, te: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    mu, sd = tr.mean(0), tr.std(0) + 1e-6
    return (tr - mu) / sd, (te - mu) / sd


def logistic_probe(ftr, ytr, fte, yte, l2: float = 1e-3, iters: int = 200) -> float:
    """Accuracy of a multinomial logistic regression (full-batch L-BFGS) on frozen features."""
    ftr, fte = _standardise(ftr, fte)
    classes = torch.unique(ytr)
    remap = {int(c): i for i, c in enumerate(classes)}
    ytr_i = torch.tensor([remap[int(v)] for v in ytr])
    W = torch.zeros(ftr.shape[1], len(classes), requires_grad=True)
    b = torch.zeros(len(classes), requires_grad=True)
    opt = torch.optim.LBFGS([W, b], max_iter=iters, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        loss = torch.nn.functional.cross_entropy(ftr @ W + b, ytr_i) + l2 * (W * W).sum()
        loss.backward()
        return loss

    opt.step(closure)
    pred = classes[(fte @ W + b).argmax(1)]
    return float((pred == yte).float().mean())


def ridge_probe(ftr, ytr, fte, yte, l2: float = 1.0) -> tuple[float, float]:
    """(R^2, relative mean absolute error %) of a ridge regression on frozen features."""
    ftr, fte = _standardise(ftr, fte)
    A = torch.cat([ftr, torch.ones(len(ftr), 1)], 1).double()
    w = torch.linalg.solve(A.T @ A + l2 * torch.eye(A.shape[1], dtype=A.dtype), A.T @ ytr.double())
    pred = torch.cat([fte, torch.ones(len(fte), 1)], 1).double() @ w
    r2 = 1 - ((pred - yte) ** 2).sum() / ((yte - yte.mean()) ** 2).sum()
    return float(r2), float(100 * (pred - yte).abs().sum() / yte.abs().sum())


def frozen_tokens(model: TactileViT, x: torch.Tensor, batch: int = 64) -> torch.Tensor:
    """(B, N, D) patch tokens of a large input tensor, eval mode, no gradients. Batches of 64 ran
    1.2x faster than 256 on 2 threads (126 vs 106 images/s; the probe's 12,000 take ~2 min)."""
    model.eval()
    with torch.no_grad():
        return torch.cat([model.tokens(x[i : i + batch]) for i in range(0, x.shape[0], batch)])


def probe_report(model: TactileViT, p, corpus_path: str | Path) -> dict:
    """Probe results of `model` and of a randomly initialised twin (same seed, same config)."""
    c = load_corpus(corpus_path)
    n_total = c["force_field"].shape[0]
    s0 = n_total - p.probe_train - p.probe_test
    X = encoder_inputs(c["force_field"], c["cell_mm"], p.image_size, s0, n_total).float()
    y = torch.from_numpy(c["label"][s0:])
    fn = torch.from_numpy(c["totals"][s0:, 0].astype(np.float64))
    ntr = p.probe_train
    torch.manual_seed(p.seed)
    scratch = TactileViT(dataclasses.replace(model.config))
    classes = c["classes"]
    hexoct = [classes.index(k) for k in ("hex", "oct") if k in classes]
    out: dict = {}
    for name, m in (("pretrained", model), ("scratch", scratch)):
        tokens = frozen_tokens(m, X)
        for pooling in PROBE_POOLINGS:
            f = pool_tokens(tokens, pooling)
            tag, l2 = (name, 1e-3) if pooling == "mean" else (f"{pooling}_{name}", GRID_L2)
            out[f"probe_accuracy_{tag}"] = logistic_probe(f[:ntr], y[:ntr], f[ntr:], y[ntr:], l2=l2)
            if len(hexoct) == 2:
                mtr, mte = torch.isin(y[:ntr], torch.tensor(hexoct)), torch.isin(y[ntr:], torch.tensor(hexoct))
                out[f"probe_hexoct_accuracy_{tag}"] = logistic_probe(f[:ntr][mtr], y[:ntr][mtr], f[ntr:][mte],
                                                                     y[ntr:][mte], l2=l2)
        f = pool_tokens(tokens, "mean")
        r2, err = ridge_probe(f[:ntr], fn[:ntr], f[ntr:], fn[ntr:])
        out[f"probe_normal_force_r2_{name}"] = r2
        out[f"probe_normal_force_err_pct_{name}"] = err
    return out
