"""`load_policy`, the one way to load a frozen export (deploy and training's checks both use it).

An export folder holds exactly what inference needs and nothing that executes on load:

    config.json              PolicyConfig (inputs, horizons, action layout, architecture)
    model.safetensors        the weights (EMA by default), including the tactile ViT
    normalizer.safetensors   the dataset's train-split normalisation as scale/offset tensors

`load_policy` reads them with json and safetensors only; a pickled checkpoint (.pt, .bin,
.ckpt, or a pickle renamed to .safetensors) is refused, since unpickling runs arbitrary code.
"""

from __future__ import annotations

from pathlib import Path

from ocra_policy.config import PolicyConfig
from ocra_policy.normalize import Normalizer
from ocra_policy.policy import DiffusionPolicy
from ocra_policy.weights import NORMALIZER_NAME, WEIGHTS_NAME, load_weights

PICKLE_SUFFIXES = (".pt", ".pth", ".bin", ".ckpt", ".pkl", ".pickle")


def load_policy(path: str | Path, weights_name: str = WEIGHTS_NAME) -> DiffusionPolicy:
    """A frozen export -> DiffusionPolicy in eval mode, ready for predict().

    `weights_name="ema.safetensors"` loads a training folder's EMA weights instead."""
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: no exported policy folder (run the export stage)")
    weights = path / weights_name
    if not weights.is_file():
        pickles = sorted(p.name for p in path.iterdir() if p.suffix in PICKLE_SUFFIXES)
        hint = f"; found {pickles}: pickled checkpoints are refused" if pickles else ""
        raise FileNotFoundError(f"{weights}: missing{hint}")
    config = PolicyConfig.load(path)
    normalizer = Normalizer.load(path / NORMALIZER_NAME)
    policy = DiffusionPolicy(config, normalizer)
    load_weights(policy, weights)
    policy.requires_grad_(False)
    return policy.eval()
