"""Metrics over takes and per action, and videos."""
