"""Where numba keeps flexdrake's compiled kernels: a folder named after the kernels' own source.

numba's `cache=True` keys a cached kernel on the modification stamp of the file that defines it, not of the files
whose kernels it calls and compiles into itself (`_packed_kernel.sensor_step` calls `serial_chain` and
`imu_readout`; the reference controller's kernel calls `serial_chain`). An edit to a callee's file alone (a `git
pull`, a local change) would then load stale machine code: a silent wrong number. `configure` points numba at
`<user cache>/flexdrake/numba/<digest>`, the digest a hash of every kernel module's source, so that any change to
any of them compiles afresh (once; ~10 s) and the compiled code always matches the source. A user's own
`NUMBA_CACHE_DIR` is left alone. (When the folder cannot be created, numba falls back to its own `__pycache__`.)
Folders of older sources are left in place (a few MB each): delete `<user cache>/flexdrake/numba` to reclaim them.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

__all__ = ["KERNEL_MODULES", "configure", "kernel_cache_dir"]

_PACKAGE = Path(__file__).resolve().parents[1]
KERNEL_MODULES = (
    "core/_packed_kernel.py",
    "core/_sample_state.py",
    "core/flat_arguments.py",
    "core/gauge_bridges.py",
    "core/imu_readout.py",
    "core/joint_motion.py",
    "core/serial_chain.py",
    "core/small_linalg.py",
    "control/hybrid_controller.py",
)
"""The modules that define numba kernels, relative to the package (tests/core/test_kernel_cache.py finds them all)."""


def kernel_cache_dir(package: Path = _PACKAGE, base: Path | None = None) -> Path:
    """The cache folder for the kernels' current source: `base`/flexdrake/numba/<16 hex digits of their SHA-256>;
    `base` defaults to $XDG_CACHE_HOME or ~/.cache."""
    digest = hashlib.sha256()
    for name in KERNEL_MODULES:
        digest.update(name.encode())
        digest.update((package / name).read_bytes())
    if base is None:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "flexdrake" / "numba" / digest.hexdigest()[:16]


def configure() -> None:
    """Sets numba's cache folder to `kernel_cache_dir()` unless the user has set NUMBA_CACHE_DIR (module docstring).
    Must run before the kernel modules are imported (their decorators choose the folder): `flexdrake.core` calls it."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    try:
        numba.config.CACHE_DIR = str(kernel_cache_dir())
    except OSError:  # a source unreadable (e.g. a zipped install): numba's own default
        pass
