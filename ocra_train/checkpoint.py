"""Training checkpoints (model, EMA and optimiser tensors as safetensors, never pickles).

The weight files themselves are ocra_policy.weights'. A training checkpoint is a folder: model / EMA / optimiser tensors in safetensors files and a
state.json (step, losses, wall time, and the hash of everything that determines training).
A run resumes only from a checkpoint with the same hash, so changing a parameter never
continues an incompatible run. Written atomically: a kill mid-save keeps the previous one.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from torch import nn

from pipeline import store
from ocra_policy.weights import EMA_NAME, WEIGHTS_NAME, load_weights

OPTIMIZER_NAME = "optimizer.safetensors"


def save_optimizer_state(opt: torch.optim.Optimizer, directory: Path) -> dict:
    """Write the optimiser's tensors to `directory`/optimizer.safetensors; returns the rest
    (param groups, scalar state) for the caller's state.json. No pickles."""
    from safetensors.torch import save_file

    sd = opt.state_dict()
    tensors, scalars = {}, {}
    for pid, st in sd["state"].items():
        for k, v in st.items():
            if isinstance(v, torch.Tensor):
                tensors[f"{pid}.{k}"] = v.detach().contiguous().clone()
            else:
                scalars[f"{pid}.{k}"] = v
    save_file(tensors, str(Path(directory) / OPTIMIZER_NAME))
    return {"param_groups": sd["param_groups"], "scalars": scalars}


def load_optimizer_state(opt: torch.optim.Optimizer, directory: Path, meta: dict) -> None:
    """Inverse of :func:`save_optimizer_state`."""
    from safetensors.torch import load_file

    tensors = load_file(str(Path(directory) / OPTIMIZER_NAME))
    per_param: dict[int, dict] = {}
    for name, v in {**tensors, **meta["scalars"]}.items():
        pid, key = name.split(".", 1)
        per_param.setdefault(int(pid), {})[key] = v
    opt.load_state_dict({"state": per_param, "param_groups": meta["param_groups"]})


def save_checkpoint(directory: str | Path, model: nn.Module, ema: nn.Module, opt: torch.optim.Optimizer, state: dict) -> None:
    from safetensors.torch import save_file

    directory = Path(directory)
    with store.atomic_path(directory) as tmp:
        tmp.mkdir(parents=True)
        save_file({k: v.detach().contiguous().clone() for k, v in model.state_dict().items()}, str(tmp / WEIGHTS_NAME))
        save_file({k: v.detach().contiguous().clone() for k, v in ema.state_dict().items()}, str(tmp / EMA_NAME))
        meta = save_optimizer_state(opt, tmp)
        (tmp / "state.json").write_text(json.dumps({**state, "optimizer": meta}, indent=1) + "\n")


def load_checkpoint(directory: str | Path, model: nn.Module, ema: nn.Module, opt: torch.optim.Optimizer, run_hash: str) -> dict | None:
    """Restore a checkpoint made with the same `run_hash`; returns its state, or None to start afresh."""
    directory = Path(directory)
    try:
        state = json.loads((directory / "state.json").read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if state.get("run_hash") != run_hash:
        return None
    load_weights(model, directory / WEIGHTS_NAME)
    load_weights(ema, directory / EMA_NAME)
    load_optimizer_state(opt, directory, state.pop("optimizer"))
    return state
