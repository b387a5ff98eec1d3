"""Scenario definitions of SPEC §5 and their CSV files."""
