"""Paper-style figures of a platoon run (PNG, matplotlib's Agg backend: no display needed)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

DPI = 110


def _save(fig, path: Path) -> Path:
  fig.tight_layout()
  fig.savefig(path, dpi=DPI)
  plt.close(fig)
  return path


def speed_plot(result, path: Path) -> Path:
  fig, ax = plt.subplots(figsize=(9, 4))
  ax.plot(result.t, result.lead_v, "k", lw=2, label="lead")
  for i, f in enumerate(result.followers, start=1):
    ax.plot(result.t, f["v"], lw=1.2, label=f"follower {i}")
  ax.set(xlabel="time (s)", ylabel="speed (m/s)", title="Speed")
  ax.grid(alpha=0.3)
  ax.legend(ncol=3, fontsize=8)
  return _save(fig, path)


def spacing_plot(result, path: Path) -> Path:
  fig, ax = plt.subplots(figsize=(9, 4))
  for i, f in enumerate(result.followers, start=1):
    ax.plot(result.t, f["gap"], lw=1.2, label=f"follower {i}")
  ax.set(xlabel="time (s)", ylabel="spacing to leader (m)", title="Spacing (bumper to bumper)")
  ax.grid(alpha=0.3)
  ax.legend(ncol=3, fontsize=8)
  return _save(fig, path)


def control_plot(result, path: Path) -> Path:
  n = len(result.followers)
  fig, axes = plt.subplots(n, 1, figsize=(9, 2.2 * n), sharex=True, squeeze=False)
  for ax, (i, f) in zip(axes[:, 0], enumerate(result.followers, start=1)):
    ax.plot(result.t, f["control"], "k", lw=1.2, label="control")
    ax.plot(result.t, f["p"], lw=0.9, label="P")
    ax.plot(result.t, f["i"], lw=0.9, label="I")
    ax.plot(result.t, f["f"], lw=0.9, label="F")
    ax.set_ylabel(f"#{i} (m/s²)")
    ax.grid(alpha=0.3)
  axes[0, 0].set_title("Control and its P / I / F terms")
  axes[0, 0].legend(ncol=4, fontsize=8)
  axes[-1, 0].set_xlabel("time (s)")
  return _save(fig, path)


def tracking_plot(result, path: Path) -> Path:
  n = len(result.followers)
  fig, axes = plt.subplots(n, 1, figsize=(9, 2.2 * n), sharex=True, squeeze=False)
  for ax, (i, f) in zip(axes[:, 0], enumerate(result.followers, start=1)):
    ax.plot(result.t, f["v"], "k", lw=1.2, label="v_ego")
    ax.plot(result.t, f["v_pid"], lw=0.9, label="v_pid")
    ax.plot(result.t, f["v_target"], lw=0.9, ls="--", label="v_target")
    ax.set_ylabel(f"#{i} (m/s)")
    ax.grid(alpha=0.3)
  axes[0, 0].set_title("Speed tracking: v_ego vs v_pid vs v_target")
  axes[0, 0].legend(ncol=3, fontsize=8)
  axes[-1, 0].set_xlabel("time (s)")
  return _save(fig, path)


def time_space_plot(result, path: Path) -> Path:
  fig, ax = plt.subplots(figsize=(9, 5))
  vmin = min(np.min(result.lead_v), *(np.min(f["v"]) for f in result.followers))
  vmax = max(np.max(result.lead_v), *(np.max(f["v"]) for f in result.followers))
  step = max(len(result.t) // 2000, 1)
  series = [(result.lead_x, result.lead_v)] + [(f["x"], f["v"]) for f in result.followers]
  for x, v in series:
    sc = ax.scatter(result.t[::step], x[::step], c=v[::step], s=1.5, cmap="viridis", vmin=vmin, vmax=vmax)
  fig.colorbar(sc, ax=ax, label="speed (m/s)")
  ax.set(xlabel="time (s)", ylabel="position (m)", title="Time-space diagram")
  ax.grid(alpha=0.3)
  return _save(fig, path)


def all_plots(result, out: Path) -> list[Path]:
  out = Path(out)
  return [speed_plot(result, out / "speed.png"), spacing_plot(result, out / "spacing.png"),
          control_plot(result, out / "control.png"), tracking_plot(result, out / "tracking.png"),
          time_space_plot(result, out / "time_space.png")]
