"""Pinocchio patient model with FES-driven muscles, plant node, batch API."""
