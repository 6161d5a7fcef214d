"""Figures (matplotlib, rendered off-screen to PNG)."""
