#!/usr/bin/env bash
# Lint, format check and type check the four packages (run by CI after the tests).
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$repo/scripts/setup.sh"
cd "$repo"
.venv/bin/ruff check workbench recon grasp rig tests scripts
.venv/bin/ruff format --check workbench recon grasp rig tests scripts
.venv/bin/pyright workbench recon grasp rig
