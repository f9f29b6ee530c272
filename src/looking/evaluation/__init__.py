"""Noise-free evaluation of camera policies and predictors (paper section 4)."""
