"""Synthesis of takes, VIO noise, recordings, splits, and reading them back."""
