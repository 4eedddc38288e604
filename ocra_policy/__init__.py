"""ocra_policy: the policy's inference side, shared by training (ocra_train) and deployment (deploy).

Its configuration (config.py: PolicyConfig, the params.yaml `policy` section and config.json),
the observation layout and feature keys (observation.py), the window's conversion (window.py),
the normaliser (normalize.py), the model forward with its encoders and fusion (policy.py,
models/), the weight files (weights.py) and `load_policy` (load.py: the eager policy); and the
frozen export deploy runs: `load_frozen_policy` (frozen.py: two torch.export programs, a DDIM
loop in plain torch, ddim.py), written by freeze.py and loaded safely by program_archive.py.
Nothing here trains; nothing here imports ocra_train or deploy.

`ocra_policy.load_policy(path)` and `ocra_policy.load_frozen_policy(path)` are imported lazily
so that `import ocra_policy` stays cheap (no torch) for modules that only read params or keys.
"""

__all__ = ["load_frozen_policy", "load_policy"]


def __getattr__(name: str):
    if name == "load_policy":
        from ocra_policy.load import load_policy

        return load_policy
    if name == "load_frozen_policy":
        from ocra_policy.frozen import load_frozen_policy

        return load_frozen_policy
    raise AttributeError(f"module 'ocra_policy' has no attribute {name!r}")
