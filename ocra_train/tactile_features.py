"""The frozen tactile ViT's features of a dataset's frames, computed once and shared by variants.

    feats = cache_tactile_features(policy, data)   # (frames, pads * (D + 3)), from the memo if made before
    feats = memo_features(vit, tactile, compute, extra="...")  # the memo: compute() on a miss only

Training runs a frozen ViT over every dataset frame up front (ocra_train.train). Variants that
share the encoder and the frames compute the same tensor: Ours and Ours w/o fusion use the same
pretrained encoder on the same dataset, which cost Weight Sort's `train` a minute of a core per
variant in `make demo` (docs/status.md, stop 38). The memo keys on everything the result depends
on: the ViT's weights, the input's bytes, what else the caller names in ``extra`` (pooling, cell
size, batch), torch's version and its thread count (a GEMM's summation order follows the thread
count), so a hit is the very tensor a fresh run would give and the trained weights are the same
bytes with or without it.

Where: ``$OCRA_FEATURE_CACHE``, else data/cache/tactile_features/ (data/ is not in git and no DVC
output lies there, so DVC never hashes it). Variants training at the same time that need the
same features take a lock on the key: the second waits and reads. Written atomically; the
MAX_ENTRIES most recently used are kept.
"""

from __future__ import annotations

import fcntl
import hashlib
import math
import os
from pathlib import Path
from typing import Callable

import torch
from safetensors.torch import load_file, save_file

from ocra_policy.observation import TACTILE
from pipeline.progress import progress_bar

DEFAULT_DIR = Path("data") / "cache" / "tactile_features"
MAX_ENTRIES = 16


def cache_dir() -> Path:
    return Path(os.environ.get("OCRA_FEATURE_CACHE") or DEFAULT_DIR)


def cache_tactile_features(policy, data: dict[str, torch.Tensor], batch: int = 64) -> torch.Tensor:
    """Frozen ViT features of every dataset frame (F, pads * (D + 3)): pooled tokens, then pad totals."""
    enc = policy.tactile_encoder
    tac = data[TACTILE]

    def compute() -> torch.Tensor:
        out = []
        with torch.inference_mode(), progress_bar("tactile features", total=math.ceil(len(tac) / batch)) as advance:
            for i in range(0, len(tac), batch):
                out.append(enc.vit_features(tac[i : i + batch].float()))
                advance()
        return torch.cat(out).clone()

    # variants with the same frozen ViT on the same frames (Ours, Ours w/o fusion) share them
    extra = f"vit_features pads {enc.n_pads} cell_mm {enc.cell_mm!r} pooling {enc.pooling} batch {batch}"
    if enc.imprint:  # named only when on: the memo's other keys stay as they were
        extra += " imprint"
    return memo_features(enc.vit, tac, compute, extra)


def features_key(vit: torch.nn.Module, tactile: torch.Tensor, extra: str = "") -> str:
    h = hashlib.sha256()
    h.update(f"torch {torch.__version__} threads {torch.get_num_threads()} {extra}".encode())
    for name, t in vit.state_dict().items():
        h.update(name.encode())
        h.update(str(t.dtype).encode() + str(tuple(t.shape)).encode())
        h.update(t.detach().contiguous().cpu().numpy().tobytes())
    h.update(str(tactile.dtype).encode() + str(tuple(tactile.shape)).encode())
    h.update(tactile.contiguous().cpu().numpy().tobytes())
    return h.hexdigest()[:32]


def memo_features(vit: torch.nn.Module, tactile: torch.Tensor, compute: Callable[[], torch.Tensor],
                  extra: str = "", where: Path | None = None) -> torch.Tensor:
    """compute()'s result for (vit, tactile, extra), from the cache when a run has made it before."""
    folder = Path(where or cache_dir())
    folder.mkdir(parents=True, exist_ok=True)
    key = features_key(vit, tactile, extra)
    path = folder / f"{key}.safetensors"
    with open(folder / f"{key}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # a variant computing this key now: wait for its file
        try:
            if path.is_file():
                try:
                    out = load_file(path)["features"]
                    os.utime(path)  # recently used: kept by _prune
                    return out
                except Exception:  # noqa: BLE001 - a damaged entry, whatever the reader says: computed again
                    path.unlink(missing_ok=True)
            out = compute()
            tmp = path.with_name(f"{path.name}.tmp{os.getpid()}")
            save_file({"features": out.contiguous()}, tmp)
            os.replace(tmp, path)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    _prune(folder)
    return out


def _prune(folder: Path) -> None:
    entries = sorted(folder.glob("*.safetensors"), key=lambda p: p.stat().st_mtime, reverse=True)
    for old in entries[MAX_ENTRIES:]:  # its lock file stays: removing one another run may hold races
        old.unlink(missing_ok=True)
