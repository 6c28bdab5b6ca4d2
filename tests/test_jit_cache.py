"""numba's cache of the compiled laws is dropped when a compiled module they call into changes (nhh_pin.jit_cache)."""

from pathlib import Path

from nhh_pin import jit_cache
from nhh_pin.jit_cache import COMPILED_MODULES, refresh

ROOT = Path(jit_cache.__file__).resolve().parent


def test_every_module_with_cached_compilations_is_listed():
    """A new module with ``cache=True`` must be in the list, or an edit of it leaves stale callers' caches."""
    found = {str(p.relative_to(ROOT)) for p in ROOT.rglob("*.py")
             if "cache=True" in p.read_text() and p.name != "jit_cache.py"}
    assert found == set(COMPILED_MODULES)


def test_an_edited_callee_drops_the_callers_caches(tmp_path):
    laws, fused = tmp_path / "laws.py", tmp_path / "fused.py"
    laws.write_text("def law(): return 1\n")
    fused.write_text("from laws import law\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    stamp = cache / "stamp"
    files = [cache / "fused.sense-12.py311.nbi", cache / "fused.sense-12.py311.1.nbc", cache / "laws.law-1.py311.nbi"]
    other = cache / "fused.cpython-311.pyc"
    for f in [*files, other]:
        f.write_text("x")
    assert refresh([laws, fused], stamp)  # no stamp yet: the caches are not known to match
    assert not any(f.exists() for f in files) and other.exists()
    for f in files:
        f.write_text("x")
    assert not refresh([laws, fused], stamp)  # unchanged sources: the caches stay
    assert all(f.exists() for f in files)
    laws.write_text("def law(): return 2\n")  # the callee edited, the caller's file untouched
    assert refresh([laws, fused], stamp)
    assert not any(f.exists() for f in files) and other.exists()


def test_an_unreadable_source_leaves_the_caches(tmp_path):
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    kept = cache / "gone.f-1.py311.nbi"
    kept.write_text("x")
    assert not refresh([tmp_path / "gone.py"], cache / "stamp")
    assert kept.exists()


def test_a_cache_that_cannot_be_deleted_leaves_the_stamp_unwritten(tmp_path, monkeypatch):
    """Where a stale cache stays, the next import must try again: the stamp is not written."""
    src = tmp_path / "laws.py"
    src.write_text("x = 1\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    stuck = cache / "laws.f-1.py311.nbi"
    stuck.write_text("x")
    real_unlink = Path.unlink

    def refuse(self, *args, **kwargs):
        if self == stuck:
            raise PermissionError("in use")
        return real_unlink(self, *args, **kwargs)

    monkeypatch.setattr(Path, "unlink", refuse)
    stamp = cache / "stamp"
    assert refresh([src], stamp) and not stamp.exists() and stuck.exists()
    monkeypatch.setattr(Path, "unlink", real_unlink)
    assert refresh([src], stamp) and stamp.exists() and not stuck.exists()
    assert not any(p.name.endswith(".tmp") for p in cache.iterdir())
