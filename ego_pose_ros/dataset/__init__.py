"""The synthetic benchmark (layer 4): takes built on real walks, VIO noise, recordings,
splits, and reading them back."""
