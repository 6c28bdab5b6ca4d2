"""The library's one per-process cache: what the convenience calls keep between calls, and how to clear it.

:func:`~nhh_pin.torques_for_wrench` and :func:`~nhh_pin.solve_wrench` are meant to be called in a
haptic loop, so they must not rebuild a :class:`~nhh_pin.Device` (milliseconds) or a renderer with its
OSQP workspace and compiled terms on every call. This module keeps, per process:

* the default device (the paper's design), built on the first call that needs it;
* for each device and each thread, the objects built for it (:func:`per_device`), the
  :class:`~nhh_pin.WrenchRenderer` of the convenience calls among them.

The devices are held **weakly**: an entry disappears with its device (the cached objects see the
device through a ``weakref.proxy``, so they do not keep it alive). Each thread gets its own objects,
so concurrent callers never share a solver's warm start or a work space, and a thread's results are
exactly those of the same calls made serially (against one renderer behind a lock: the same
throughput under the GIL, ``nhh-bench --threads``, but results that depend on the interleaving).
An entry found stale (the device's transmission
replaced since it was built) is rebuilt, so a call never uses stale limits.

:func:`clear_caches` empties it, together with the memoised pure functions of the library (the
URDF text of a design, the 3-RRR constants and home centres of a geometry), which cannot be stale
but hold memory.
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Callable
from typing import Any, TypeVar, cast

from ..errors import InputError
from ..kinematics.ik import home_wrap_centers
from ..kinematics.rrr import rrr_constants
from ..model import Device
from ..model.urdf import clear_urdf_cache
from .osqp_embedded import clear_build_failures

__all__ = ["cache_info", "clear_caches", "default_device", "per_device"]

T = TypeVar("T")


class _Cache:
    """The state of the cache (one instance, :data:`_CACHE`)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.default: Device | None = None
        self.entries: weakref.WeakKeyDictionary[Device, threading.local] = weakref.WeakKeyDictionary()
        self.built = 0


_CACHE = _Cache()


def default_device() -> Device:
    """The paper-design :class:`~nhh_pin.Device`, built once per process (until :func:`clear_caches`)."""
    dev = _CACHE.default
    if dev is None:
        with _CACHE.lock:
            if _CACHE.default is None:
                _CACHE.default = Device()
            dev = _CACHE.default
    return dev


def per_device(device: Device | None, key: str, build: Callable[[Device], T], stale: Callable[[T], bool]) -> T:
    """The object ``key`` of ``device`` for the calling thread: cached, or ``build(proxy)`` when missing or stale.

    Parameters
    ----------
    device : Device or None
        The device (None: :func:`default_device`).
    key : str
        What is cached (one object per device, thread and key).
    build : callable
        Builds the object from the device, given as a ``weakref.proxy`` (the cache must not keep
        the device alive through the object).
    stale : callable
        True when a cached object no longer fits its device (then it is rebuilt).

    Raises
    ------
    InputError
        ``device`` is neither a :class:`~nhh_pin.Device` nor None.
    """
    dev = default_device() if device is None else device
    if not isinstance(dev, Device) or isinstance(dev, weakref.ProxyTypes):
        raise InputError(f"device: expected a nhh_pin.Device or None, got {type(dev).__name__}")
    local = _CACHE.entries.get(dev)
    if local is None:
        with _CACHE.lock:
            local = _CACHE.entries.get(dev)
            if local is None:
                local = threading.local()
                _CACHE.entries[dev] = local
    slot: dict[str, Any] | None = getattr(local, "slot", None)
    if slot is None:
        slot = local.slot = {}
    obj = slot.get(key)
    if obj is None or stale(obj):
        obj = slot[key] = build(cast(Device, weakref.proxy(dev)))
        with _CACHE.lock:
            _CACHE.built += 1
    return cast(T, obj)


def cache_info() -> dict[str, int]:
    """What the cache holds: ``{"default_device": 0 or 1, "devices": n, "built": m}``.

    ``devices``: devices with entries now; ``built``: objects built since the process started (or
    since :func:`clear_caches`), in every thread.
    """
    return {"default_device": int(_CACHE.default is not None), "devices": len(_CACHE.entries), "built": _CACHE.built}


def clear_caches() -> None:
    """Empty every cache of the library (this module's, the memoised pure functions, the failed solver builds).

    The next convenience call rebuilds what it needs. The cached objects are the library's own
    (never handed out): they see their device through a weak proxy and are used only within a
    call, while the caller holds the device.
    """
    with _CACHE.lock:
        _CACHE.default = None
        _CACHE.entries = weakref.WeakKeyDictionary()
        _CACHE.built = 0
    clear_urdf_cache()
    clear_build_failures()
    rrr_constants.cache_clear()
    home_wrap_centers.cache_clear()
