"""PoseReg: optical flow -> small CNN -> causal LSTM (phi_t) -> MLP -> kinematic state z_t.

The LSTM is unidirectional and carries its state, so running it frame by frame with the
returned state gives the same outputs as running it on the whole sequence.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class NetConfig:
    flow_shape: tuple[int, int, int] = (2, 30, 40)
    """Input flow grid (channels, height, width)."""
    channels: tuple[int, ...] = (16, 32, 64)
    """Conv channels; each conv halves the grid (stride 2)."""
    feature: int = 128
    """CNN feature size fed to the LSTM."""
    hidden: int = 128
    """LSTM hidden size: the visual context phi_t has this many numbers."""
    mlp: tuple[int, ...] = (256,)
    """Hidden layers of the MLP from phi_t to z_t."""
    state_dim: int = 119
    """Size of the kinematic state z (11 + 2 x joints)."""


class PoseRegNet(nn.Module):
    def __init__(self, cfg: NetConfig):
        super().__init__()
        self.cfg = cfg
        layers, c_in = [], cfg.flow_shape[0]
        for c in cfg.channels:
            layers += [nn.Conv2d(c_in, c, 3, stride=2, padding=1), nn.ReLU()]
            c_in = c
        self.cnn = nn.Sequential(*layers, nn.Flatten())
        with torch.no_grad():
            n = self.cnn(torch.zeros(1, *cfg.flow_shape)).shape[1]
        self.project = nn.Sequential(nn.Linear(n, cfg.feature), nn.ReLU())
        self.lstm = nn.LSTM(cfg.feature, cfg.hidden, batch_first=True)
        mlp, d = [], cfg.hidden
        for h in cfg.mlp:
            mlp += [nn.Linear(d, h), nn.ReLU()]
            d = h
        self.head = nn.Sequential(*mlp, nn.Linear(d, cfg.state_dim))

    def forward(self, flow: torch.Tensor, state=None):
        """flow (B, T, C, H, W) -> z (B, T, D), phi (B, T, hidden), LSTM state."""
        if flow.ndim != 5 or tuple(flow.shape[2:]) != self.cfg.flow_shape:
            shape = ", ".join(map(str, self.cfg.flow_shape))
            raise ValueError(f"expected flow of shape (B, T, {shape}), found {tuple(flow.shape)}")
        B, T = flow.shape[:2]
        feat = self.project(self.cnn(flow.reshape(B * T, *self.cfg.flow_shape)))
        phi, state = self.lstm(feat.reshape(B, T, -1), state)
        return self.head(phi), phi, state
