"""Model weights as safetensors, never pickles: the file names of an export and strict loading.

Both sides use this: training writes weights with `save_weights`, `load_policy` reads them with
`load_weights` (safetensors.torch.load_file: no code runs on load).
"""

from __future__ import annotations

from pathlib import Path

from torch import nn

from pipeline import store

WEIGHTS_NAME = "model.safetensors"
EMA_NAME = "ema.safetensors"
NORMALIZER_NAME = "normalizer.safetensors"


def save_weights(module: nn.Module, path: str | Path, metadata: dict[str, str] | None = None) -> Path:
    from safetensors.torch import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().contiguous().clone() for k, v in module.state_dict().items()}
    with store.atomic_path(path) as tmp:
        save_file(state, str(tmp), metadata=metadata or {})
    return path


def load_weights(module: nn.Module, path: str | Path) -> None:
    """Strict load of a safetensors state dict (safetensors.torch.load_file: no code runs)."""
    from safetensors.torch import load_file

    path = Path(path)
    if path.suffix != ".safetensors":
        raise ValueError(f"{path}: only .safetensors weights are loaded (pickled checkpoints are refused)")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing weights")
    try:
        state = load_file(str(path))
    except Exception as e:  # safetensors raises its own error types for malformed headers
        raise ValueError(f"{path}: not a safetensors file ({e}); pickled checkpoints are refused") from None
    try:
        missing, unexpected = module.load_state_dict(state, strict=False)
    except RuntimeError as e:  # shape mismatches
        raise ValueError(f"{path}: weights do not match the model built from config.json: {str(e)[:300]}") from None
    if missing or unexpected:
        raise ValueError(f"{path}: weights do not match the model: missing {missing[:5]}, unexpected {unexpected[:5]}")
