"""Numerics: session folders, rig geometry, ray casting, simulation, estimation (no Qt)."""
