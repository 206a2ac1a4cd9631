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


def _overlay(result, path: Path, key: str, ylabel: str, title: str, with_lead: bool) -> Path:
  """One line per follower (and the lead) on one axis."""
  fig, ax = plt.subplots(figsize=(9, 4))
  if with_lead:
    ax.plot(result.t, result.lead_v, "k", lw=2, label="lead")
  for i, f in enumerate(result.followers, start=1):
    ax.plot(result.t, f[key], lw=1.2, label=f"follower {i}")
  ax.set(xlabel="time (s)", ylabel=ylabel, title=title)
  ax.grid(alpha=0.3)
  ax.legend(ncol=3, fontsize=8, loc="upper right")
  return _save(fig, path)


def _per_follower(result, path: Path, series: list[tuple[str, str, dict]], unit: str, title: str) -> Path:
  """One axis per follower, each with the same series (trace key, label, line style)."""
  n = len(result.followers)
  fig, axes = plt.subplots(n, 1, figsize=(9, 2.2 * n), sharex=True, squeeze=False)
  for ax, (i, f) in zip(axes[:, 0], enumerate(result.followers, start=1)):
    for key, label, style in series:
      ax.plot(result.t, f[key], label=label, **style)
    ax.set_ylabel(f"#{i} ({unit})")
    ax.grid(alpha=0.3)
  axes[0, 0].set_title(title)
  axes[0, 0].legend(ncol=len(series), fontsize=8, loc="upper right")
  axes[-1, 0].set_xlabel("time (s)")
  return _save(fig, path)


def speed_plot(result, path: Path) -> Path:
  return _overlay(result, path, "v", "speed (m/s)", "Speed", with_lead=True)


def spacing_plot(result, path: Path) -> Path:
  return _overlay(result, path, "gap", "spacing to leader (m)", "Spacing (bumper to bumper)", with_lead=False)


def control_plot(result, path: Path) -> Path:
  series = [("control", "control", {"color": "k", "lw": 1.2}), ("p", "P", {"lw": 0.9}), ("i", "I", {"lw": 0.9}),
            ("f", "F", {"lw": 0.9})]
  return _per_follower(result, path, series, "m/s²", "Control and its P / I / F terms")


def tracking_plot(result, path: Path) -> Path:
  series = [("v", "v_ego", {"color": "k", "lw": 1.2}), ("v_pid", "v_pid", {"lw": 0.9}),
            ("v_target", "v_target", {"lw": 0.9, "ls": "--"})]
  return _per_follower(result, path, series, "m/s", "Speed tracking: v_ego vs v_pid vs v_target")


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


def ss_index_plot(metrics: dict, path: Path) -> Path:
  """The paper's SS index (definition, with its closed form dashed) and the speed amplification per
  follower and phase: above 0 (index) or 1 (amplification) the disturbance grows."""
  fig, (ax_i, ax_a) = plt.subplots(1, 2, figsize=(10, 3.6))
  followers = metrics["followers"]
  names = sorted({ph["phase"] for f in followers for ph in f["phases"]}, key=lambda n: n != "acceleration")
  idx = np.arange(1, len(followers) + 1)
  for name, marker in zip(names, "os^v"):
    rows = [next((ph for ph in f["phases"] if ph["phase"] == name), None) for f in followers]
    get = lambda key, rows=rows: [np.nan if r is None or r[key] is None else r[key] for r in rows]  # noqa: E731
    line = ax_i.plot(idx, get("index"), marker=marker, label=f"{name}: definition")[0]
    ax_i.plot(idx, get("index_closed_form"), marker=marker, ls="--", color=line.get_color(), alpha=0.6,
              label=f"{name}: closed form")
    ax_a.plot(idx, get("amplification"), marker=marker, label=name)
  ax_i.axhline(0.0, color="k", lw=0.8)
  ax_a.axhline(1.0, color="k", lw=0.8)
  ax_i.set(xlabel="follower", ylabel="SS index I", title="SS index per follower and phase")
  ax_a.set(xlabel="follower", ylabel="speed swing / leader's", title="Amplification per phase")
  for ax in (ax_i, ax_a):
    ax.set_xticks(idx)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
  return _save(fig, path)


def all_plots(result, out: Path, metrics: dict | None = None) -> list[Path]:
  out = Path(out)
  figs = [speed_plot(result, out / "speed.png"), spacing_plot(result, out / "spacing.png"),
          control_plot(result, out / "control.png"), tracking_plot(result, out / "tracking.png"),
          time_space_plot(result, out / "time_space.png")]
  if metrics is not None and any(f["phases"] for f in metrics["followers"]):
    figs.append(ss_index_plot(metrics, out / "ss_index.png"))
  return figs
