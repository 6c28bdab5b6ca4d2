"""numba's on-disk cache of the compiled laws, dropped when a compiled module they call into has changed.

numba (``cache=True``) keys a function's cached machine code on its own source file's time stamp and size only.
A compiled function that calls compiled functions of *other* modules (the fused cycle calls the laws, the laws the
compiled terms) keeps running the code its cache was built with after those modules change: an edited safety law
would not be in the fused cycle until ``fused.py`` itself changed. :func:`refresh` therefore hashes the sources of
every module with compiled functions (:data:`COMPILED_MODULES`) and, when the hash differs from the one stamped
beside the caches, deletes their cached compilations (``__pycache__/<module>.*.nbi`` and ``.nbc``) before any is
loaded; the package calls it on import. Only the caches next to the sources are handled (numba's default when the
package's folder is writable): with ``NUMBA_CACHE_DIR`` set they are elsewhere and not refreshed (clear that folder
after changing the sources); a read-only install cannot change without a reinstall, which changes every time stamp.
A process that imported the old sources and compiles after another one refreshed may still write an old cache
(not reproduced by a review that tried). Importing this module runs :func:`refresh_package`.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from pathlib import Path

__all__ = ["COMPILED_MODULES", "refresh", "refresh_package"]

#: The package's modules with compiled (cached) functions, relative to the package folder.
COMPILED_MODULES = ("model/compiled_terms.py", "kinematics/compiled_warm.py", "control/wrench_laws.py",
                    "control/laws.py", "control/position_laws.py", "control/qp.py", "control/osqp_embedded.py",
                    "control/exact_qp.py", "control/fused.py", "closed_chain/friction.py",
                    "analysis/zwidth/one_dof.py")


def refresh(sources: Sequence[Path], stamp: Path) -> bool:
    """Delete the cached compilations of ``sources`` if their joint hash differs from ``stamp``'s; True if it did.

    The stamp is rewritten with the new hash. Files that cannot be read, deleted or written are left as they are
    (the cache then behaves as numba's own).
    """
    digest = hashlib.sha256()
    for path in sources:
        try:
            digest.update(path.read_bytes())
        except OSError:
            return False
        digest.update(b"\0")
    new = digest.hexdigest()
    try:
        if stamp.read_text().strip() == new:
            return False
    except OSError:
        pass
    cleared = True
    for path in sources:
        cache = path.parent / "__pycache__"
        for pattern in (f"{path.stem}.*.nbi", f"{path.stem}.*.nbc"):
            for f in cache.glob(pattern):
                try:
                    f.unlink()
                except FileNotFoundError:  # another process deleted it first
                    pass
                except OSError:
                    cleared = False
    if cleared:  # the stamp says the caches match the sources: never while a stale one is left
        try:
            stamp.parent.mkdir(exist_ok=True)
            tmp = stamp.with_name(f"{stamp.name}.{os.getpid()}.tmp")
            tmp.write_text(new + "\n")
            os.replace(tmp, stamp)  # whole or not at all, for a process reading it at the same time
        except OSError:
            pass
    return True


def refresh_package() -> bool:
    """:func:`refresh` for this package's :data:`COMPILED_MODULES` (stamp: ``__pycache__/compiled_sources.sha256``)."""
    root = Path(__file__).resolve().parent
    return refresh([root / m for m in COMPILED_MODULES], root / "__pycache__" / "compiled_sources.sha256")


refresh_package()
