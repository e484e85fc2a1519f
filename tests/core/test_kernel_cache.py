"""The kernels' cache folder follows their source: every module with a numba kernel is hashed, and a change to any
of them (a callee's file alone included) names another folder, so that stale machine code is never loaded."""

import re
import shutil
from pathlib import Path

import numba

from flexdrake.core import _kernel_cache

PACKAGE = Path(_kernel_cache.__file__).resolve().parents[1]


def test_every_module_with_a_numba_kernel_is_hashed():
    with_kernels = {
        str(path.relative_to(PACKAGE))
        for path in PACKAGE.rglob("*.py")
        if re.search(r"@numba\.(njit|jit)", path.read_text(encoding="utf-8"))
    }
    assert with_kernels == set(_kernel_cache.KERNEL_MODULES)


def test_a_change_to_any_kernel_module_names_another_folder(tmp_path):
    copy = tmp_path / "flexdrake"
    for name in _kernel_cache.KERNEL_MODULES:
        (copy / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(PACKAGE / name, copy / name)
    base = tmp_path / "cache"
    before = _kernel_cache.kernel_cache_dir(copy, base)
    assert before == _kernel_cache.kernel_cache_dir(PACKAGE, base)  # the same source, the same folder
    assert before.parent == base / "flexdrake" / "numba"
    folders = {before}
    for name in _kernel_cache.KERNEL_MODULES:
        (copy / name).write_text((copy / name).read_text(encoding="utf-8") + "\n# edited\n", encoding="utf-8")
        folders.add(_kernel_cache.kernel_cache_dir(copy, base))
    assert len(folders) == 1 + len(_kernel_cache.KERNEL_MODULES)


def test_numba_uses_it_unless_the_user_chose_a_folder(monkeypatch, tmp_path):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(numba.config, "CACHE_DIR", "")
    _kernel_cache.configure()
    assert numba.config.CACHE_DIR == str(_kernel_cache.kernel_cache_dir(base=tmp_path))
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path / "mine"))
    _kernel_cache.configure()
    assert numba.config.CACHE_DIR == str(tmp_path / "mine")
