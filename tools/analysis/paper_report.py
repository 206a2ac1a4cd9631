"""`longpilot paper`'s figures (per experiment and variant, A beside B) and report.html."""
from __future__ import annotations

import html
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tools.analysis.plots import DPI  # noqa: E402

RUN_COLUMNS = [("mean_amplification", "mean amplification", "{:.3f}"), ("max_amplification", "max amplification",
                                                                        "{:.3f}"),
               ("ss_index_max", "SS index max", "{:+.3f}"), ("overshoot_max_mps", "overshoot (m/s)", "{:.3f}"),
               ("settling_time_max_s", "settling max (s)", "{:.1f}"),
               ("steady_oscillation_mps", "steady p-p (m/s)", "{:.3f}"),
               ("p_term_max_mps2", "max |P| (m/s²)", "{:.2f}")]


def _panels(n: int, title: str, height: float = 2.6):
  fig, axes = plt.subplots(1, n, figsize=(5.2 * n, height), sharey=True, squeeze=False)
  fig.suptitle(title, fontsize=10)
  return fig, axes[0]


def _save(fig, path: Path) -> None:
  fig.tight_layout()
  fig.savefig(path, dpi=DPI)
  plt.close(fig)


def experiment_figures(root: Path, entry: dict) -> list[str]:
  """The paper's figures for one experiment, per variant; paths relative to root."""
  out = []
  figdir = root / "figures"
  figdir.mkdir(exist_ok=True)
  by_variant: dict[str, list[tuple[str, str]]] = {}
  for label, run in entry["runs"].items():
    side, variant = label.rsplit("/", 1)
    by_variant.setdefault(variant, []).append((side, run["out"]))
  for variant, runs in by_variant.items():
    traces = [(side, np.load(root / rel / "trace.npz")) for side, rel in runs]
    metrics = [(side, json.loads((root / rel / "metrics.json").read_text())) for side, rel in runs]
    stem = f"{entry['name']}-{variant}"
    n = len(traces)
    fig, axes = _panels(n, f"{entry['name']} ({variant}): speed of every vehicle")
    for ax, (side, tr) in zip(axes, traces):
      ax.plot(tr["t"], tr["lead_v"], "k", lw=2, label="lead")
      for i in range(1, 1000):
        if f"v{i}" not in tr:
          break
        ax.plot(tr["t"], tr[f"v{i}"], lw=1.0, label=f"#{i}")
      ax.set(title=side, xlabel="time (s)", ylabel="speed (m/s)")
      ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=3, loc="upper right")
    _save(fig, figdir / f"{stem}-speed.png")
    fig, axes = _panels(n, f"{entry['name']} ({variant}): follower 1's P, I and F terms")
    for ax, (side, tr) in zip(axes, traces):
      for key, name in (("control1", "control"), ("p1", "P"), ("i1", "I"), ("f1", "F")):
        ax.plot(tr["t"], tr[key], lw=1.2 if key == "control1" else 0.9, label=name)
      ax.set(title=side, xlabel="time (s)", ylabel="m/s²")
      ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=4, loc="upper right")
    _save(fig, figdir / f"{stem}-terms.png")
    fig, axes = _panels(n, f"{entry['name']} ({variant}): follower 1's v_ego, v_pid, v_target")
    for ax, (side, tr) in zip(axes, traces):
      ax.plot(tr["t"], tr["v1"], "k", lw=1.2, label="v_ego")
      ax.plot(tr["t"], tr["v_pid1"], lw=0.9, label="v_pid")
      ax.plot(tr["t"], tr["v_target1"], lw=0.9, ls="--", label="v_target")
      ax.set(title=side, xlabel="time (s)", ylabel="m/s")
      ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=3, loc="upper right")
    _save(fig, figdir / f"{stem}-tracking.png")
    fig, (ax_i, ax_a) = plt.subplots(1, 2, figsize=(10.4, 3.2))
    fig.suptitle(f"{entry['name']} ({variant}): SS index and amplification per follower", fontsize=10)
    for side, m in metrics:
      idx = np.arange(1, len(m["followers"]) + 1)
      for phase, ls in (("acceleration", "-"), ("deceleration", "--")):
        rows = [next((ph for ph in f["phases"] if ph["phase"] == phase), None) for f in m["followers"]]
        ax_i.plot(idx, [np.nan if r is None or r["index"] is None else r["index"] for r in rows], marker="o", ls=ls,
                  label=f"{side}, {phase}")
        ax_a.plot(idx, [np.nan if r is None or r["amplification"] is None else r["amplification"] for r in rows],
                  marker="o", ls=ls, label=f"{side}, {phase}")
    ax_i.axhline(0.0, color="k", lw=0.8)
    ax_a.axhline(1.0, color="k", lw=0.8)
    ax_i.set(xlabel="follower", ylabel="SS index I")
    ax_a.set(xlabel="follower", ylabel="speed swing / leader's")
    for ax in (ax_i, ax_a):
      ax.grid(alpha=0.3)
      ax.legend(fontsize=7, loc="upper right")
    _save(fig, figdir / f"{stem}-ss_index.png")
    out += [f"figures/{stem}-{k}.png" for k in ("speed", "terms", "tracking", "ss_index")]
  return out


def _cell(v, fmt: str) -> str:
  return "n/a" if v is None else fmt.format(v)


def _badge(ok: bool | None) -> str:
  if ok is None:
    return '<b style="color:#666">no side run</b>'
  color, text = ("#1a7f37", "reproduced") if ok else ("#cf222e", "not reproduced")
  return f'<b style="color:{color}">{text}</b>'


ENGINE_TEXT = {
  "lockstep": "Every run goes through the full CAN path of the lockstep simulator.",
  "batch": "The runs go through the batch engine (the lockstep engine's numeric code on arrays, equal to it within "
           "1e-6 m/s for the linear planner, 1e-3 m/s for the MPC), side runs with sim switches included.",
}


def write_paper_report(root: Path, paper: dict) -> Path:
  parts = []
  for e in paper["experiments"]:
    head = "<th>engine</th>" + "".join(f"<th>{html.escape(h)}</th>" for _, h, _ in RUN_COLUMNS)
    rows = "".join(
      f'<tr><td style="text-align:left"><a href="{html.escape(r["out"])}/report.html">{html.escape(label)}</a></td>'
      f'<td>{html.escape(r.get("engine", paper["engine"]))}</td>'
      + "".join(f"<td>{_cell(r[k], fmt)}</td>" for k, _, fmt in RUN_COLUMNS) + "</tr>"
      for label, r in e["runs"].items())
    settings = "".join(f"<li><b>{html.escape(k)}</b>: {html.escape(v)}</li>" for k, v in e["settings"].items())
    variants = ""
    for v, res in e["variants"].items():
      side = ""
      if res["side_runs"]:
        side = "<ul>" + "".join(f"<li>without the {html.escape(c['element'])} ({html.escape(c['description'])}): "
                                f"{_badge(c['reproduced'])}; {html.escape(c['measured'])}"
                                + (f" (side runs on the {html.escape(c['engine'])} engine)" if c.get("engine") else "")
                                + "</li>"
                                for c in res["side_runs"]) + "</ul>"
      variants += f"<li><b>{html.escape(v)}</b>: {_badge(res['reproduced'])}. {html.escape(res['measured'])}{side}</li>"
    figs = "".join(f'<figure><img src="{html.escape(f)}" alt="{html.escape(f)}"></figure>' for f in e["figures"])
    parts.append(f"""<section><h2>{html.escape(e['name'])}: {_badge(e['reproduced'])}
<small>(verdict with the authors' code: {html.escape(e['verdict_variant'])})</small></h2>
<table class="cmp"><tr><th>claim</th><td>{html.escape(e['claim'])}</td></tr>
<tr><th>criterion</th><td>{html.escape(e['criterion'])}</td></tr>
<tr><th>measured</th><td>{html.escape(e['measured'])}</td></tr></table>
<p>Settings:</p><ul>{settings}</ul>
<table><tr><th>run</th>{head}</tr>{rows}</table>
<p>Verdict per variant:</p><ul>{variants}</ul>{figs}</section>""")
  page = f"""<!doctype html>
<html><head><meta charset="utf-8"><title>longpilot paper</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}}
table{{border-collapse:collapse;margin:0.5em 0}}td,th{{border:1px solid #ccc;padding:4px 8px;text-align:right}}
table.cmp td,table.cmp th{{text-align:left}}figure{{margin:1em 0}}img{{max-width:100%}}section{{margin-bottom:3em}}
</style></head><body><h1>Reproducing "Significance of Low-level Controller for String Stability under ACC"</h1>
<p>{len(paper['experiments'])} experiments, {paper['runs_total']} platoon runs of {paper['followers']} followers
(engine {html.escape(paper['engine'])}) in {paper['runtime_s']:.0f} s. {ENGINE_TEXT[paper['engine']]} The numbers are
measured, the verdicts computed from them against the criterion shown.</p>
{''.join(parts)}</body></html>
"""
  path = root / "report.html"
  path.write_text(page)
  return path
