#!/usr/bin/env bash
# Idempotent set-up on a fresh Debian machine: the system library open3d needs, a Python 3.12 venv in .venv,
# and this package installed into it (editable, with the dev tools). Quiet when everything is already there.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  echo "bootstrap: installing libusb-1.0-0 (needed by open3d)" >&2
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq && $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
fi

find_python312() {
  for candidate in python3.12 "$(command -v pyenv >/dev/null 2>&1 && pyenv root 2>/dev/null)/versions/3.12"*/bin/python3.12 \
                   /root/.pyenv/versions/3.12*/bin/python3.12 /usr/local/bin/python3.12 /usr/bin/python3.12; do
    if [ -n "$candidate" ] && "$candidate" -c 'import sys; assert sys.version_info[:2] == (3, 12)' 2>/dev/null; then
      echo "$candidate"; return 0
    fi
  done
  return 1
}

stamp=.venv/.afi-installed
if [ ! -x .venv/bin/python ] || [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ] || [ setup.py -nt "$stamp" ]; then
  PY=$(find_python312) || { echo "bootstrap: Python 3.12 is required (LeRobot 0.6 needs it); install it first" >&2; exit 1; }
  [ -x .venv/bin/python ] || "$PY" -m venv .venv
  echo "bootstrap: installing afi-bt and its dependencies into .venv (first time: a few minutes)" >&2
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -e ".[dev,ray]"
  touch "$stamp"
fi
