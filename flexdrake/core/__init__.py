"""The numerical core: numpy and scipy only, no pydrake.

Link parameters and the link-file loader (`params`, `link_file`), the curvature fit, the pose (series and exact),
the endpoint wrench, the estimator that composes them, the exact static rod (the independent truth), spatial
maths, argument checks, the paper's load cases, and the gauge-log CSV I/O with the `flexdrake` command line.
Everything here runs without Drake installed-in-the-process: `tests/core/test_no_drake.py` holds that.
"""

from flexdrake.core import _kernel_cache

_kernel_cache.configure()  # before any kernel module is imported (their cache folder: `_kernel_cache`)
