"""panda_shim: panda's host API and safety models over python-can (longpilot's own code)."""
from panda_shim.panda import MemoryPanda, Panda
from panda_shim.safety import SafetyMode, make_safety

__all__ = ["Panda", "MemoryPanda", "SafetyMode", "make_safety"]
