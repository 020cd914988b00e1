"""Experiments and controller tuning over many simulated trials, on Ray (local by default)."""
