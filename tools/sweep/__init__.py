"""`longpilot sweep`: platoon configs over grids and random samples on the batch engine (spec.py: the
definition; run.py: chunks, executors, atomic results; report.py: heatmaps; maps.py: preset SS maps)."""
