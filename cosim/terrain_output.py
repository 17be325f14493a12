"""Terrain outputs of a run: height snapshots (.npz) and a PNG of the final terrain around the wheel path.

Snapshots ``terrain_start.npz``, ``terrain_t<time>s.npz`` every ``every_n_steps`` and ``terrain_end.npz``
(also written when a run fails) hold: ``heights_m`` and ``initial_heights_m`` (shape nx x ny, node (i, j)
at x_min + i*spacing, y_min + j*spacing), ``x_min_m``, ``y_min_m``, ``spacing_m``, ``time_s`` and every
per-node soil layer (e.g. ``scm_plastic_sinkage_m``).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .errors import OutputError


class TerrainSnapshots:
    """Observer: saves the shared terrain at the start, periodically, and at the end."""

    def __init__(self, terrain, out_dir, n_steps: int, every_n_steps: int = 0, t0_s: float = 0.0):
        self.terrain, self.out = terrain, Path(out_dir)
        self.n_steps, self.every = n_steps, int(every_n_steps)
        self.last_time_s = t0_s
        self.path_x = [math.inf, -math.inf]
        self.path_y = [math.inf, -math.inf]
        self.files: list[str] = []
        self.save("terrain_start.npz", t0_s)  # before the first step changes anything

    def save(self, name: str, time_s: float) -> None:
        tr = self.terrain
        layers = {f"{k}": v for k, v in tr.layers.items() if k != "height"}
        path = self.out / name
        try:
            np.savez_compressed(path, heights_m=tr.heights, initial_heights_m=tr.initial_heights, x_min_m=tr.x_min_m,
                                y_min_m=tr.y_min_m, spacing_m=tr.spacing_m, time_s=time_s, **layers)
        except OSError as exc:  # a full disk: one line naming the file and the time, earlier files stay
            raise OutputError(path, time_s, exc) from None
        self.files.append(path.name)

    def on_step(self, n, t_s, states, results, master):
        self.last_time_s = t_s
        if n % 50 == 0:  # the path extent for the plot; no need to look every step
            self._extend_path(states)
        if self.every and n and n % self.every == 0 and n != self.n_steps:  # the end has its own file
            self.save(f"terrain_t{t_s:09.3f}s.npz", t_s)

    def _extend_path(self, states):
        for state in states:
            x, y = state.position_m[0], state.position_m[1]
            self.path_x = [min(self.path_x[0], x), max(self.path_x[1], x)]
            self.path_y = [min(self.path_y[0], y), max(self.path_y[1], y)]

    def close(self, error):
        self.save("terrain_end.npz", self.last_time_s)
        try:
            self.files.append(plot_final_terrain(self.terrain, self.out / "terrain_final.png", self.path_x,
                                                 self.path_y, self.last_time_s).name)
        except Exception as exc:  # a plot must never hide the run's own result or error
            (self.out / "terrain_final.png.error.txt").write_text(f"terrain plot failed: {exc}\n")


def plot_final_terrain(terrain, path: Path, path_x, path_y, time_s: float, margin_m: float = 0.3) -> Path:
    """Height change (mm) around the wheel path, top view, plus the profile along the track."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xs = terrain.x_min_m + terrain.spacing_m * np.arange(terrain.shape[0])
    ys = terrain.y_min_m + terrain.spacing_m * np.arange(terrain.shape[1])
    if not math.isfinite(path_x[0]):
        path_x, path_y = [xs[0], xs[-1]], [ys[0], ys[-1]]
    keep_x = (xs >= path_x[0] - margin_m) & (xs <= path_x[1] + margin_m)
    keep_y = (ys >= path_y[0] - margin_m) & (ys <= path_y[1] + margin_m)
    change_mm = 1000.0 * (terrain.heights - terrain.initial_heights)[np.ix_(keep_x, keep_y)]
    limit = max(float(np.abs(change_mm).max()), 1e-3)
    fig, (top, side) = plt.subplots(2, 1, figsize=(10, 6), gridspec_kw={"height_ratios": [2, 1]})
    mesh = top.pcolormesh(xs[keep_x], ys[keep_y], change_mm.T, cmap="RdBu_r", vmin=-limit, vmax=limit,
                          shading="nearest")
    top.set_aspect("equal")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title(f"terrain height change at t = {time_s:.2f} s (rut < 0 < piled soil)")
    fig.colorbar(mesh, ax=top, label="height change (mm)")
    track = int(np.argmin(np.abs(ys - 0.5 * (path_y[0] + path_y[1]))))
    side.plot(xs[keep_x], 1000.0 * terrain.initial_heights[keep_x, track], "k--", lw=1, label="initial")
    side.plot(xs[keep_x], 1000.0 * terrain.heights[keep_x, track], "C3", lw=1, label="final")
    side.set_xlabel("x (m)")
    side.set_ylabel(f"z at y = {ys[track]:.3f} m (mm)")
    side.legend(loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
