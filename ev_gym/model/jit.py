"""Compile options shared by the kernel's entry points.

`NO_ALLOC`: for compiled functions that only read and write arrays they are given (never allocate): without
numba's reference counting of array views (`_nrt=False`) and with IEEE division (`error_model="numpy"`: x / 0
gives inf instead of raising; every divisor is validated > 0 at parameter construction) one kernel step takes
about half the time (docs/architecture.md). The stages are ordinary cached njit functions: LLVM inlines them at
link time, so forcing numba-level inlining (`inline="always"`) bought no speed and cost 4x the cold compile.
A function compiled this way cannot create arrays (numba raises at compile time if it tries).
"""

from __future__ import annotations

NO_ALLOC = {"cache": True, "error_model": "numpy", "_nrt": False}
