import subprocess
import sys

import jax
import pytest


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
