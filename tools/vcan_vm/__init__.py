"""Run a command inside a throwaway QEMU VM whose kernel has SocketCAN (vcan0 up)."""
