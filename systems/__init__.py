"""Shipped system files and parameter sets (package data)."""
