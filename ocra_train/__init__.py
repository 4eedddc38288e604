"""ocra_train: the training side: datasets, augmentation, training, export, tactile MAE pretraining.

The policy itself (config, encoders, forward, loading) is ocra_policy's. `ocra_train.load_policy`
is ocra_policy.load_policy, kept for callers of the export's documented entry point; imported
lazily so that `import ocra_train` stays cheap (no torch).
"""

__all__ = ["load_policy"]


def __getattr__(name: str):
    if name == "load_policy":
        from ocra_policy.load import load_policy

        return load_policy
    raise AttributeError(f"module 'ocra_train' has no attribute {name!r}")
