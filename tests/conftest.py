import os
import shutil
import subprocess
import sys
import tempfile

import jax
import pytest


def pytest_configure(config):
    """One persistent compilation cache for the whole test run, in a fresh temporary
    directory, shared with the interpreters the tests start (through the environment):
    a program compiled by one test module is read back by the next one that needs it
    instead of being compiled again. Compile counts are unaffected (JAX reports a
    read-back as a compilation), and nothing outlives the run. Under pytest-xdist
    (``-n``, the default of ``pyproject.toml``) the workers use the controller's cache,
    and each runs JAX's CPU client on one thread."""
    worker = os.environ.get("PYTEST_XDIST_WORKER")  # pytest -n: the controller's cache
    cache_dir = os.environ.get("JAX_COMPILATION_CACHE_DIR") if worker else None
    if not cache_dir:
        cache_dir = tempfile.mkdtemp(prefix="nanogel-test-xla-")
        config.add_cleanup(lambda: shutil.rmtree(cache_dir, ignore_errors=True))
    settings = {"jax_compilation_cache_dir": cache_dir,
                "jax_persistent_cache_min_compile_time_secs": 0,
                "jax_persistent_cache_min_entry_size_bytes": 0}
    for name, value in settings.items():
        jax.config.update(name, value)
        os.environ[name.upper()] = str(value)
    if worker:
        # one thread per worker: the workers share the cores, and the small kernels of a
        # test's runs never change threads (docs/performance.md, "CPU layout")
        os.environ.setdefault("PJRT_NPROC", "1")


@pytest.fixture(autouse=True, scope="module")
def _fresh_programs():
    """Each test module starts without the compiled programs of the others (they would
    stay in nanogel_jax.cache, holding their memory maps, for the whole session)."""
    from nanogel_jax import cache

    cache.clear()
    yield
    cache.clear()


@pytest.fixture
def x64():
    """Run the test in float64 (jax_enable_x64), restoring the default afterwards."""
    with jax.enable_x64(True):
        yield


@pytest.fixture
def fresh_python():
    """``run(code)``: the code in a new interpreter (what it imports is its own), returning
    the finished process after checking that it exited 0."""

    def run(code: str) -> subprocess.CompletedProcess:
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=120)
        assert done.returncode == 0, done.stderr[-2000:]
        return done

    return run
