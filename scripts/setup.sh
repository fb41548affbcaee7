#!/usr/bin/env bash
# Set up the workbench on this machine, doing only what is missing:
# Debian libraries that Open3D and VTK load, the project venv .venv with the pinned packages,
# and the four packages installed into it. Safe to run again; prints nothing when all is there.
# With --browser also Debian's chromium, which the review's browser tests drive.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"

debs=(libusb-1.0-0 libgl1 libegl1 libx11-6 libegl-mesa0 libgl1-mesa-dri)
if [ "${1:-}" = "--browser" ]; then debs+=(chromium); fi
missing=()
for deb in "${debs[@]}"; do
  dpkg-query -W -f='${Status}' "$deb" 2>/dev/null | grep -q "install ok installed" || missing+=("$deb")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing Debian packages: ${missing[*]}"
  sudo_cmd=""
  [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

if [ -L .venv ]; then
  exit 0  # a worktree borrowing another checkout's venv: that checkout installs it
fi
python=${PYTHON:-python3.11}
command -v "$python" >/dev/null 2>&1 || python=python3
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv with $($python --version)"
  "$python" -m venv .venv
fi
stamp=.venv/.fiberbond-env-stamp
want=$(cat environment.txt pyproject.toml | sha256sum | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "setup: installing pinned Python packages from environment.txt into .venv"
  .venv/bin/python -m pip install -q --disable-pip-version-check -r environment.txt
  .venv/bin/python -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation \
    -e . --config-settings editable_mode=compat
  echo "$want" > "$stamp"
fi
