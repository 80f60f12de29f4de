"""A numba cache left by older sources is dropped before the kernel loads it (stale layout indices)."""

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
