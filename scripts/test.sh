#!/usr/bin/env bash
# Set up if needed (with the browser the review's tests drive), then run the whole test suite.
# Extra arguments go to pytest.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$repo/scripts/setup.sh" --browser
cd "$repo"
export VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow NUMBA_CACHE_DIR="$repo/.numba_cache"
exec .venv/bin/python -m pytest "$@"
