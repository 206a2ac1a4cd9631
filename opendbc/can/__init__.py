"""opendbc's Python CAN API: CANPacker, CANParser, CANDefine, plus a vectorized bulk decoder."""
from opendbc.can.bulk import decode_frames
from opendbc.can.dbc import DBCError, DBCWarning, load_dbc
from opendbc.can.packer import CANPacker
from opendbc.can.parser import CANDefine, CANParser

__all__ = ["CANPacker", "CANParser", "CANDefine", "decode_frames", "load_dbc", "DBCError", "DBCWarning"]
