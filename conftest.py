"""Root conftest: loaded before any test or doctest module imports numba."""

import os

# pytest-xdist workers share the machine's cores: one numba thread each avoids oversubscription,
# which makes numba's parallel kernels spin instead of work.
if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
