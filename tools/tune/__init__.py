"""`longpilot tune`: the paper's §5 gain-tuning procedure on the batch engine (procedure.py; cli.py)."""
