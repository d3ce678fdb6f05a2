"""Preset and exploration-reading names (no JAX import: the command line's --help reads them)."""

EXPLORATION_READINGS = ("paper_box", "paper_text")
PRESETS = ("smoke", "quick", "paper", "paper-conflict", "paper-ensemble", "paper-comfort",
           "paper-lambda")
