"""The simulator's choices, in a module light enough for the command line to import at start-up."""

from __future__ import annotations

__all__ = ["CONTROL_MODES", "PASSIVE_MODES", "SCENARIO_KINDS"]

CONTROL_MODES = ("none", "0A", "1A", "active", "semi")
"""Damper modes: no dampers, constant 0 A, constant 1 A, active (F_alg), semi-active (Eq. 13)."""
PASSIVE_MODES = CONTROL_MODES[:3]
"""The damper modes without a controller: no dampers, constant 0 A, constant 1 A."""
SCENARIO_KINDS = ("full", "nominal")
"""Scenarios: rest, start-up, nominal, run-down; or the nominal steady state only."""
