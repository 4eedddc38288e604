"""Neural network modules of ocra_train (encoders, policy heads)."""
