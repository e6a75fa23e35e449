"""Analyses of trained runs (read a run directory, write tables and figures)."""
