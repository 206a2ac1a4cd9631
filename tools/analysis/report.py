"""report.html: the run's configuration, the string-stability table and the figures."""
from __future__ import annotations

import html
import json
from pathlib import Path

# (metrics key, header, format); None prints as "n/a" (its reason is in metrics.json's null_reasons)
COLUMNS = [("index", "#", "{}"), ("planner", "planner", "{}"), ("max_abs_dv_mps", "max |Δv| (m/s)", "{:.3f}"),
           ("amplification", "amplification", "{:.3f}"), ("min_spacing_m", "min spacing (m)", "{:.2f}"),
           ("min_time_gap_s", "min time gap (s)", "{:.2f}"), ("overshoot_mps", "overshoot (m/s)", "{:.3f}"),
           ("ss_index", "SS index", "{:+.3f}"), ("settling_time_s", "settling (s)", "{:.1f}"),
           ("steady_oscillation_mps", "steady p-p (m/s)", "{:.3f}")]


def cell(value, fmt: str) -> str:
  return "n/a" if value is None else fmt.format(value)


def table_rows(metrics: dict) -> list[list[str]]:
  return [[cell(f[key], fmt) for key, _, fmt in COLUMNS] for f in metrics["followers"]]


def verdict(metrics: dict) -> str:
  if metrics["collision"]:
    return "collision!"
  if metrics["string_stable"] is None:
    return "string stability undetermined: " + metrics.get("null_reasons", {}).get("string_stable", "")
  return "string stable" if metrics["string_stable"] else "string unstable (some follower amplifies)"


def text_table(metrics: dict) -> str:
  head = [h for _, h, _ in COLUMNS]
  rows = table_rows(metrics)
  widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
  line = lambda cells: "  ".join(c.rjust(w) for c, w in zip(cells, widths))  # noqa: E731
  unsettled = [f["index"] for f in metrics["followers"] if not f["settled"]]
  notes = [f"not settled when the run ended: followers {unsettled}"] if unsettled else []
  return "\n".join([line(head), line(["-" * w for w in widths]), *map(line, rows), "", f"platoon: {verdict(metrics)}",
                    *notes])


def write_report(out: Path, metrics: dict, config: dict, images: list[Path]) -> Path:
  out = Path(out)
  head = "".join(f"<th>{html.escape(h)}</th>" for _, h, _ in COLUMNS)
  body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in table_rows(metrics))
  figs = "".join(f'<figure><img src="{html.escape(p.name)}" alt="{html.escape(p.stem)}"></figure>' for p in images)
  lead = metrics["lead_max_abs_dv_mps"]
  end = metrics["disturbance_end_s"]
  page = f"""<!doctype html>
<html><head><meta charset="utf-8"><title>longpilot sim report</title>
<style>body{{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}}
table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:4px 8px;text-align:right}}
figure{{margin:1em 0}}img{{max-width:100%}}pre{{background:#f6f6f6;padding:1em;overflow:auto}}</style></head>
<body><h1>longpilot sim</h1>
<p>Platoon: <b>{html.escape(verdict(metrics))}</b>. Lead max |Δv| {lead:.3f} m/s; disturbance
{metrics['disturbance_start_s']:.1f}–{'∞' if end is None else f'{end:.1f}'} s of {metrics['duration_s']:.1f} s.</p>
<table><tr>{head}</tr>{body}</table>
{figs}
<h2>Per-phase indices</h2><pre>{html.escape(json.dumps([f['phases'] for f in metrics['followers']], indent=1))}</pre>
<h2>Configuration</h2><pre>{html.escape(json.dumps(config, indent=2))}</pre>
</body></html>
"""
  path = out / "report.html"
  path.write_text(page)
  return path
