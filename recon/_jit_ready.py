"""Numba's compiler set up on import, for a process that forks workers (`recon.parallel`).

A process's first call of any compiled kernel (`recon._flood`, `recon._thin`, ...) first
builds numba's typing and target contexts, about 0.3 s of CPU whether the kernel then comes
from the cache or is compiled. Imported in the pool's server, this is done once there, and
every worker forked from it starts with the contexts ready (docs/benchmarks.md, issue 14).
"""

from __future__ import annotations

from numba.core.registry import cpu_target

# numba declares both as its own cached-property class, which pyright cannot see through.
cpu_target.typing_context.refresh()  # pyright: ignore[reportAttributeAccessIssue]
cpu_target.target_context.refresh()  # pyright: ignore[reportAttributeAccessIssue]
