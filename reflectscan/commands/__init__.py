"""Subcommands of ``reflectscan``, one module each."""
