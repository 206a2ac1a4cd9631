#!/usr/bin/env bash
# Install longpilot onto a Comma-like Linux device, or into a target root for testing.
#   tools/deploy/install.sh [--root DIR] [--prefix /opt/longpilot] [--log-root /data/longpilot]
# Puts the stack in ROOT/PREFIX (own venv with the pinned packages, the compiled MPC solver), a
# systemd unit ROOT/etc/systemd/system/longpilot.service running `longpilot manager --device`
# after bringing SocketCAN up at 500 kbit/s. tools/deploy/uninstall.sh takes it all away again.
set -euo pipefail
ROOT=/ PREFIX=/opt/longpilot LOG_ROOT=/data/longpilot
while [ $# -gt 0 ]; do
  case "$1" in
    --root) ROOT="$2"; shift 2 ;;
    --prefix) PREFIX="$2"; shift 2 ;;
    --log-root) LOG_ROOT="$2"; shift 2 ;;
    *) echo "install.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
SRC="$(cd "$(dirname "$0")/../.." && pwd)"
DEST="${ROOT%/}${PREFIX}"
UNIT_DIR="${ROOT%/}/etc/systemd/system"
mkdir -p "$DEST" "$UNIT_DIR"
tar -C "$SRC" --exclude=./.venv --exclude=./out --exclude=./build --exclude=./.git --exclude='__pycache__' \
    --exclude=./selfdrive/controls/lib/planners/generated -cf - . | tar -C "$DEST" -xf -
make -C "$DEST" setup
cat > "$UNIT_DIR/longpilot.service" <<UNIT
[Unit]
Description=longpilot longitudinal ACC stack (Honda Civic Bosch)
After=network.target

[Service]
Type=simple
WorkingDirectory=${PREFIX}
ExecStartPre=${PREFIX}/tools/deploy/can_up.sh
ExecStart=${PREFIX}/.venv/bin/longpilot manager --device --log-root ${LOG_ROOT}
KillSignal=SIGINT
TimeoutStopSec=15
Restart=no

[Install]
WantedBy=multi-user.target
UNIT
echo "installed longpilot in $DEST; unit $UNIT_DIR/longpilot.service"
echo "on the device: systemctl daemon-reload && systemctl enable --now longpilot"
