"""Session setup shared by every test process.

One JAX persistent compilation cache per test session, in a fresh temporary folder that the
pytest-xdist workers and the notebook's kernel inherit through the environment: many tests build
the same smoke-sized env and PPO step, and XLA compiling the same program again in another test,
file or worker is most of what the 2-core CI machine spends. A cache hit skips only XLA's
compilation of an identical program (JAX still traces every function), so every test runs the
code path it would without the cache. A folder the caller names in JAX_COMPILATION_CACHE_DIR is
used as is (and kept).
"""

import os
import shutil
import sys
import tempfile

_OWNED = None
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _OWNED = tempfile.mkdtemp(prefix="wildlma-jax-cache-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _OWNED
    # Programs that take XLA under half a second to compile are not worth the disk round trip.
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")


def pytest_configure(config):
    if "jax" in sys.modules:  # imported before this file (a plugin): set what the env var would
        import jax

        jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])


def pytest_unconfigure(config):
    if _OWNED is not None and not hasattr(config, "workerinput"):  # the process that made it
        shutil.rmtree(_OWNED, ignore_errors=True)
