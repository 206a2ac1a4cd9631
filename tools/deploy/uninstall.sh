#!/usr/bin/env bash
# Remove what install.sh put on the device (or in the target root).
#   tools/deploy/uninstall.sh [--root DIR] [--prefix /opt/longpilot]
set -euo pipefail
ROOT=/ PREFIX=/opt/longpilot
while [ $# -gt 0 ]; do
  case "$1" in
    --root) ROOT="$2"; shift 2 ;;
    --prefix) PREFIX="$2"; shift 2 ;;
    *) echo "uninstall.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
UNIT="${ROOT%/}/etc/systemd/system/longpilot.service"
if [ "${ROOT%/}" = "" ] && command -v systemctl >/dev/null && [ -f "$UNIT" ]; then
  systemctl disable --now longpilot || true
fi
rm -f "$UNIT"
rm -rf "${ROOT%/}${PREFIX}"
echo "removed longpilot from ${ROOT%/}${PREFIX}"
