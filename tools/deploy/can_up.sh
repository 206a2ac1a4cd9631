#!/usr/bin/env bash
# Bring up the car's SocketCAN interfaces at 500 kbit/s (the Civic's powertrain and radar buses).
set -euo pipefail
BITRATE="${LONGPILOT_CAN_BITRATE:-500000}"
for dev in ${LONGPILOT_CAN_DEVICES:-can0 can1 can2}; do
  if [ ! -e "/sys/class/net/$dev" ]; then
    echo "can_up: $dev not present (is the CAN adapter connected?)" >&2
    exit 1
  fi
  ip link set "$dev" down
  ip link set "$dev" type can bitrate "$BITRATE" restart-ms 100
  ip link set "$dev" up
done
