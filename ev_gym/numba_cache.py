"""Keep numba's on-disk cache of the kernel consistent with the package's sources.

numba's `cache=True` revalidates a cached function only against its OWN source file. The kernel's functions
read compile-time constants from other modules (the layout's parameter/state/output indices) and inline
stages from other files, so after an update of, say, `layout.py` a cached `motor.py` function would keep the
old indices and return wrong numbers without any error. `invalidate_if_stale()` (run on `import ev_gym`,
before anything is compiled or loaded) fingerprints every source file of the package, the Python and numba
versions, and deletes the package's cached `*.nbi`/`*.nbc` files when the fingerprint changed.

Scope: ev_gym's own cache files only: those numba writes beside the sources (`__pycache__/` inside the package)
and, if `NUMBA_CACHE_DIR` is set, those in the package's folders there (numba files the cache of a function
defined in folder F under NUMBA_CACHE_DIR/<F's name>_<sha1 of F's absolute path>), never another package's
cache in the same NUMBA_CACHE_DIR.
"""

from __future__ import annotations

import hashlib
import os
import sys
from importlib import metadata
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
STAMP_NAME = "numba_sources.sha256"
CACHE_SUFFIXES = (".nbi", ".nbc")


def sources_fingerprint(package_dir: Path = PACKAGE_DIR) -> str:
    """sha256 over the package's .py files (path and bytes), the Python version and the numba version."""
    digest = hashlib.sha256()
    try:
        numba_version = metadata.version("numba")
    except metadata.PackageNotFoundError:
        numba_version = "none"
    digest.update(f"{sys.version_info[:3]} numba {numba_version}\n".encode())
    for path in sorted(package_dir.rglob("*.py")):
        digest.update(str(path.relative_to(package_dir)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def user_cache_dirs(package_dir: Path = PACKAGE_DIR) -> list[Path]:
    """The folders under NUMBA_CACHE_DIR (none if unset) that hold the package's caches, named as numba's
    cache locator names them (numba.core.caching, `get_suitable_cache_subpath`): one per source folder."""
    if not os.environ.get("NUMBA_CACHE_DIR"):
        return []
    folders = sorted({os.path.abspath(p.parent) for p in package_dir.rglob("*.py")})
    return [Path(os.environ["NUMBA_CACHE_DIR"]) / f"{os.path.basename(f)}_{hashlib.sha1(f.encode()).hexdigest()}"
            for f in folders]


def cache_files(package_dir: Path = PACKAGE_DIR) -> list[Path]:
    """numba cache files of the package: beside its sources and in its own folders under NUMBA_CACHE_DIR."""
    found = [p for p in package_dir.rglob("*") if p.suffix in CACHE_SUFFIXES and p.is_file()]
    for folder in user_cache_dirs(package_dir):
        if folder.is_dir():
            found += [p for p in folder.iterdir() if p.suffix in CACHE_SUFFIXES and p.is_file()]
    return found


def invalidate_if_stale(package_dir: Path = PACKAGE_DIR) -> int:
    """Delete the package's numba cache files if the sources changed since the last stamp. Returns how many
    were deleted. A package directory that cannot be written is left alone (numba cannot cache there either)."""
    stamp = package_dir / "__pycache__" / STAMP_NAME
    fingerprint = sources_fingerprint(package_dir)
    try:
        if stamp.read_text().strip() == fingerprint:
            return 0
    except OSError:
        pass
    removed = 0
    for path in cache_files(package_dir):
        try:
            path.unlink()
            removed += 1
        except OSError:
            pass
    try:
        stamp.parent.mkdir(exist_ok=True)
        tmp = stamp.with_name(f"{STAMP_NAME}.{os.getpid()}.tmp")
        tmp.write_text(fingerprint + "\n")
        os.replace(tmp, stamp)
    except OSError:
        pass
    return removed
