"""Registers the predictive-maintenance environments (filled in by the maintenance family)."""
