#!/usr/bin/env bash
# Set up if needed, then run the main job on the bundled sample dataset (outputs in runs/sample),
# ending with the review sheet of its study.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$repo/scripts/setup.sh"
cd "$repo"
export VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow NUMBA_CACHE_DIR="$repo/.numba_cache"
.venv/bin/python -m workbench pipeline datasets/sample --out runs/sample "$@"
# then the review sheet of the sample study (renders of every plan; prints its path)
exec .venv/bin/python -m workbench review runs/sample/study --dataset datasets/sample \
  --calib runs/sample/calib.json --out runs/sample/review
