"""Tactile processing: DIS displacement fields, force models and metrics (its benchmark is ocra/bench/tactile.py)."""
