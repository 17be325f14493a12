"""Writes bumps.npy: a 4 m x 0.4 m height map (2 cm grid, rows along x) with smooth bumps up to 3 cm.

Deterministic (fixed seed), so the file can be regenerated: python examples/data/make_bumps.py
"""
from pathlib import Path

import numpy as np

spacing_m = 0.02
x = np.arange(0.0, 4.0 + 1e-9, spacing_m)
y = np.arange(-0.2, 0.2 + 1e-9, spacing_m)
rng = np.random.default_rng(7)
heights = np.zeros((x.size, y.size))
for centre in rng.uniform(1.0, 3.8, 12):
    width = rng.uniform(0.08, 0.25)
    heights += rng.uniform(0.005, 0.03) * np.exp(-((x[:, None] - centre) / width) ** 2) * np.ones_like(y)[None, :]
np.save(Path(__file__).with_name("bumps.npy"), heights)
