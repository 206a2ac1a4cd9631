"""longpilot's own opendbc: DBC files and an opendbc-compatible Python CAN layer."""
from opendbc.can.dbc import DBC_PATH

__all__ = ["DBC_PATH"]
