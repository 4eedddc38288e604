"""ocra_policy: the policy's inference side, shared by training (ocra_train) and deployment (deploy).

Its configuration (config.py: PolicyConfig, the params.yaml `policy` section and config.json),
the observation layout and feature keys (observation.py), the normaliser (normalize.py), the
model forward with its encoders and fusion (policy.py, models/), the weight files (weights.py)
and `load_policy` (load.py). Nothing here trains; nothing here imports ocra_train or deploy.

`ocra_policy.load_policy(path)` is imported lazily so that `import ocra_policy` stays cheap
(no torch) for modules that only read params or observation keys.
"""

__all__ = ["load_policy"]


def __getattr__(name: str):
    if name == "load_policy":
        from ocra_policy.load import load_policy

        return load_policy
    raise AttributeError(f"module 'ocra_policy' has no attribute {name!r}")
