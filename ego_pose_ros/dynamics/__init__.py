"""The MuJoCo humanoid under control: PD tracking (the zero-residual controller)."""
