#!/usr/bin/env bash
# Set up if needed, then run the main job on the bundled sample dataset (outputs in runs/sample).
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$repo/scripts/setup.sh"
cd "$repo"
export VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow NUMBA_CACHE_DIR="$repo/.numba_cache"
exec .venv/bin/python -m workbench pipeline datasets/sample --out runs/sample "$@"
