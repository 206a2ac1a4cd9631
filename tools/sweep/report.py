"""OUT/report.html of a sweep: per pair of swept fields, a heatmap of the max amplification over the platoon's
followers (the worst over the other swept fields), the string-stable region (max amplification <= 1, no
collision) outlined; the analytic planner-only boundary k tau = 2 where the pair is the linear planner's
(linear_k, plannerParams.linearTimeHeadway). Random fields are drawn as scatter plots (no grid to outline).
"""
from __future__ import annotations

import html
import itertools
from pathlib import Path

import numpy as np

from tools.sweep.spec import Sweep

K_NAME, TAU_NAME = "linear_k", "plannerParams.linearTimeHeadway"


def save_figure(fig, path: Path) -> Path:
  """Lay out, write (PNG at the reports' resolution) and free a figure."""
  import matplotlib.pyplot as plt
  fig.tight_layout()
  fig.savefig(path, dpi=110)
  plt.close(fig)
  return path


def config_table(out: Path, sweep: Sweep) -> dict[str, np.ndarray]:
  """Per config: each swept field's value, max_amplification (over followers; NaN if none defined) and
  collision (any follower)."""
  import pyarrow.parquet as pq
  t = pq.read_table(Path(out) / "results.parquet").to_pydict()
  ids = np.asarray(t["config_id"])
  n = int(ids.max()) + 1 if len(ids) else 0
  amp = np.full(n, np.nan)
  collision = np.zeros(n, bool)
  values = {k: [None] * n for k in sweep.swept}
  for r, cid in enumerate(ids):
    a = t["amplification"][r]
    if a is not None and np.isfinite(a):
      amp[cid] = a if np.isnan(amp[cid]) else max(amp[cid], a)
    collision[cid] |= bool(t["collision"][r])
    for k in sweep.swept:
      values[k][cid] = t[k][r]
  return {"max_amplification": amp, "collision": collision,
          **{k: np.asarray(v, dtype=object) for k, v in values.items()}}


def _axis(values: np.ndarray) -> tuple[np.ndarray, list, bool]:
  """(position of each config on the axis, tick labels, numeric?)."""
  uniq = list(dict.fromkeys(values.tolist()))
  numeric = all(isinstance(u, (int, float)) and not isinstance(u, bool) for u in uniq)
  if numeric:
    uniq = sorted(uniq)
  pos = np.array([uniq.index(v) for v in values.tolist()])
  return pos, uniq, numeric


def region_edges(inside: np.ndarray) -> list[tuple[tuple[float, float], tuple[float, float]]]:
  """The outline of the True cells of a (rows, cols) grid as cell-edge segments in imshow coordinates (cell
  (r, c) spans c +- 0.5, r +- 0.5): every edge between an inside cell and an outside cell or the border."""
  padded = np.pad(inside, 1, constant_values=False)
  edges = []
  for r, c in zip(*np.nonzero(inside)):
    if not padded[r, c + 1]:      # below
      edges.append(((c - 0.5, r - 0.5), (c + 0.5, r - 0.5)))
    if not padded[r + 2, c + 1]:  # above
      edges.append(((c - 0.5, r + 0.5), (c + 0.5, r + 0.5)))
    if not padded[r + 1, c]:      # left
      edges.append(((c - 0.5, r - 0.5), (c - 0.5, r + 0.5)))
    if not padded[r + 1, c + 2]:  # right
      edges.append(((c + 0.5, r - 0.5), (c + 0.5, r + 0.5)))
  return edges


def heatmap(table: dict, xname: str, yname: str, path: Path, gridded: bool) -> Path:
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  from matplotlib.colors import TwoSlopeNorm
  amp, coll = table["max_amplification"], table["collision"]
  fig, ax = plt.subplots(figsize=(6.4, 4.8))
  finite = amp[np.isfinite(amp)]
  hi = max(float(finite.max()) if finite.size else 1.5, 1.05)
  lo = min(float(finite.min()) if finite.size else 0.5, 0.95)
  norm = TwoSlopeNorm(vmin=lo, vcenter=1.0, vmax=hi)
  if gridded:
    xi, xs, xnum = _axis(table[xname])
    yi, ys, ynum = _axis(table[yname])
    z = np.full((len(ys), len(xs)), -np.inf)
    c = np.zeros_like(z, bool)
    for k in range(len(amp)):
      a = amp[k] if np.isfinite(amp[k]) else np.inf if coll[k] else -np.inf
      z[yi[k], xi[k]] = max(z[yi[k], xi[k]], a)
      c[yi[k], xi[k]] |= coll[k]
    shown = np.where(np.isfinite(z), z, np.nan)
    im = ax.imshow(shown, origin="lower", aspect="auto", cmap="RdBu_r", norm=norm)
    stable = (z <= 1.0) & ~c
    for (x0, y0), (x1, y1) in region_edges(stable):
      ax.plot([x0, x1], [y0, y1], "k-", linewidth=2.0)
    for (r, q) in zip(*np.nonzero(c)):
      ax.text(q, r, "x", ha="center", va="center", color="k")
    ax.set_xticks(range(len(xs)), [f"{v:g}" if xnum else str(v) for v in xs], rotation=45)
    ax.set_yticks(range(len(ys)), [f"{v:g}" if ynum else str(v) for v in ys])
    if {xname, yname} == {K_NAME, TAU_NAME} and xnum and ynum:
      # k tau = 2 in the axes' index coordinates (piecewise-linear between the grid values)
      ks, taus = (xs, ys) if xname == K_NAME else (ys, xs)
      kk = np.linspace(min(ks), max(ks), 200)
      tt = 2.0 / kk
      ok = (tt >= min(taus)) & (tt <= max(taus))
      kx, ty = np.interp(kk[ok], ks, np.arange(len(ks))), np.interp(tt[ok], taus, np.arange(len(taus)))
      ax.plot(*((kx, ty) if xname == K_NAME else (ty, kx)), "g--", linewidth=2, label="k tau = 2 (planner only)")
      ax.legend(loc="upper right", fontsize=8)
  else:
    x, y = table[xname].astype(float), table[yname].astype(float)
    im = ax.scatter(x, y, c=np.where(np.isfinite(amp), amp, np.nan), cmap="RdBu_r", norm=norm, s=18)
    ax.scatter(x[coll], y[coll], marker="x", c="k", s=24, label="collision")
    stable = (amp <= 1.0) & ~coll
    ax.scatter(x[stable], y[stable], facecolors="none", edgecolors="k", s=40, linewidths=0.8, label="string stable")
    ax.legend(loc="upper right", fontsize=8)
  fig.colorbar(im, ax=ax, label="max amplification over followers")
  ax.set_xlabel(xname)
  ax.set_ylabel(yname)
  ax.set_title("string-stable region (max amplification <= 1) outlined; x = collision", fontsize=9)
  return save_figure(fig, path)


def write_report(out: Path, sweep: Sweep) -> Path:
  out = Path(out)
  table = config_table(out, sweep)
  varying = [k for k in sweep.swept if len(set(table[k].tolist())) > 1]
  figs = []
  for n, (xname, yname) in enumerate(itertools.combinations(varying, 2)):
    gridded = xname in sweep.grid and yname in sweep.grid
    figs.append((xname, yname, heatmap(table, xname, yname, out / f"heatmap_{n}.png", gridded)))
  if len(varying) <= 1:   # one axis: the worst amplification along it
    name = (varying or sweep.swept)[0]
    figs.append((name, "", _line(table, name, out / "amplification.png")))
  amp = table["max_amplification"]
  stable = int(np.sum((amp <= 1.0) & ~table["collision"]))
  rows = "".join(f"<h2>{html.escape(x)}{' x ' + html.escape(y) if y else ''}</h2><img src='{p.name}'>"
                 for x, y, p in figs)
  text = (f"<html><head><meta charset='utf-8'><title>longpilot sweep</title></head><body>"
          f"<h1>Sweep: {len(amp)} configs x {sweep.followers} followers, scenario {html.escape(sweep.scenario)}</h1>"
          f"<p>swept: {html.escape(', '.join(sweep.swept))}; fixed: {html.escape(str(sweep.fixed))}; "
          f"{sweep.duration():g} s each. String stable (every follower's amplification <= 1, no collision): "
          f"{stable} of {len(amp)} configs.</p>{rows}</body></html>\n")
  (out / "report.html").write_text(text)
  return out / "report.html"


def _line(table: dict, name: str, path: Path) -> Path:
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  pos, xs, numeric = _axis(table[name])
  amp = table["max_amplification"]
  worst = [np.nanmax(amp[pos == i]) if np.isfinite(amp[pos == i]).any() else np.nan for i in range(len(xs))]
  fig, ax = plt.subplots(figsize=(6.4, 4.0))
  ax.plot(xs if numeric else range(len(xs)), worst, "o-")
  ax.axhline(1.0, color="k", linestyle="--", linewidth=1)
  ax.set_xlabel(name)
  ax.set_ylabel("max amplification over followers")
  return save_figure(fig, path)
