"""A numba cache left by older sources is dropped before the kernel loads it (stale layout indices)."""

import os
import shutil
import subprocess
import sys

from ev_gym import numba_cache


def _fake_package(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "model" / "__pycache__").mkdir(parents=True)
    (pkg / "model" / "layout.py").write_text("MASS = 0\n")
    (pkg / "model" / "motor.py").write_text("def f(p): return p[0]\n")
    return pkg


def test_cache_files_are_deleted_when_any_source_changes_and_kept_otherwise(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    pkg = _fake_package(tmp_path)
    cached = pkg / "model" / "__pycache__" / "motor.f-1.py311.nbi"
    cached.write_bytes(b"x")
    assert numba_cache.invalidate_if_stale(pkg) == 1  # no stamp yet: unknown provenance, dropped
    cached.write_bytes(b"x")
    assert numba_cache.invalidate_if_stale(pkg) == 0 and cached.exists()  # same sources: kept
    (pkg / "model" / "layout.py").write_text("MASS = 1\n")  # another file than the cached function's
    assert numba_cache.invalidate_if_stale(pkg) == 1 and not cached.exists()


def test_fingerprint_depends_on_every_source_file(tmp_path):
    pkg = _fake_package(tmp_path)
    before = numba_cache.sources_fingerprint(pkg)
    shutil.copy(pkg / "model" / "motor.py", pkg / "model" / "extra.py")
    assert numba_cache.sources_fingerprint(pkg) != before


def test_importing_ev_gym_leaves_a_stamp_of_the_current_sources():
    code = "import ev_gym, ev_gym.numba_cache as c; print((c.PACKAGE_DIR / '__pycache__' / c.STAMP_NAME).read_text())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == numba_cache.sources_fingerprint()


def test_cleanup_under_numba_cache_dir_touches_only_the_packages_own_cache_files(tmp_path, monkeypatch):
    # real numba caches for two packages in one NUMBA_CACHE_DIR: only the fake ev_gym's are dropped
    pkg = _fake_package(tmp_path)
    jitted = "from numba import njit\n\n@njit(cache=True)\ndef {}(x):\n    return x + 1\n"
    (pkg / "model" / "motor.py").write_text(jitted.format("f"))
    other = tmp_path / "other_pkg"
    other.mkdir()
    (other / "model_other.py").write_text(jitted.format("g"))
    cache_dir = tmp_path / "numba_cache"
    code = (f"import sys; sys.path[:0] = [{str(pkg / 'model')!r}, {str(other)!r}]; "
            "import motor, model_other; print(motor.f(1) + model_other.g(1))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "NUMBA_CACHE_DIR": str(cache_dir)})
    assert run.stdout.strip() == "4"  # f(1) + g(1), each compiled and cached
    all_cached = sorted(p for p in cache_dir.rglob("*") if p.suffix in numba_cache.CACHE_SUFFIXES)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache_dir))
    ours = numba_cache.cache_files(pkg)
    assert ours and all("motor.f" in p.name for p in ours)
    theirs = [p for p in all_cached if p not in ours]
    assert theirs and all("model_other.g" in p.name for p in theirs)
    assert numba_cache.invalidate_if_stale(pkg) == len(ours)
    assert not any(p.exists() for p in ours) and all(p.exists() for p in theirs)
