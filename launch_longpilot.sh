#!/usr/bin/env bash
# Start longpilot on the car (openpilot users know launch_openpilot.sh): the real-time stack on
# SocketCAN can0/can1/can2. Extra arguments go to `longpilot manager`, e.g. --planner mpc.
set -euo pipefail
cd "$(dirname "$(readlink -f "$0")")"
[ -x .venv/bin/longpilot ] || make setup
exec .venv/bin/longpilot manager --device "$@"
