"""Memory estimates made before a sample is built: the state's size from its counts, and
a sample that cannot fit refused before any candidate pair is listed."""

import math

import jax
import jax.numpy as jnp
import pytest

import nanogel_jax as ng
from nanogel_jax import lattice, memory


def _nbytes(tree):
    return sum(math.prod(x.shape) * x.dtype.itemsize for x in jax.tree_util.tree_leaves(tree))


@pytest.mark.parametrize("rows,cols,options", [(2, 3, {}), (5, 10, {}),
                                               (4, 6, {"r_cut": 2.6, "skin": 0.5})])
def test_state_bytes_is_the_size_of_the_state(x64, rows, cols, options):
    """The formula of the memory module against the arrays of a built state (float32 and
    float64): equal up to the few scalars (step, key, error codes) it leaves out."""
    model = ng.make_model(rows, cols, **options)
    for dtype in (jnp.float32, jnp.float64):
        state = ng.init_state(model, 0, dtype)
        estimate = memory.state_bytes(model.slot_capacity, model.topology.n_perimeter,
                                      model.incident_capacity, model.topology.n_units,
                                      state.neighbours.idx.shape[-1],
                                      jnp.dtype(dtype).itemsize, model.force_capacity,
                                      model.force_incident_capacity)
        assert 0 <= _nbytes(state) - estimate <= 64
        # counted from the model alone, before any state is built: the unit neighbour
        # list at its allocation bound, so from above, and close
        assert estimate <= model.state_bytes(jnp.dtype(dtype).itemsize) <= 1.05 * estimate


def test_a_sample_that_cannot_fit_is_refused_before_its_pairs_are_listed(monkeypatch):
    def listing(*args, **kwargs):
        raise AssertionError("candidate pairs listed before the memory check")

    monkeypatch.setattr(memory, "available_bytes", lambda: 2**20)  # 1 MiB
    monkeypatch.setattr(lattice.Topology, "candidate_pairs", listing)
    with pytest.raises(ValueError, match=r"a 12x15 sample \(r_cut \+ skin = 2.2: about \d+ "
                                         r"candidate pairs, 180 units\) would need about "
                                         r"[\d.]+ GiB of memory; this machine has 0.000977 "
                                         r"GiB available"):
        ng.make_model(12, 15)


def test_check_fits():
    memory.check_fits("x", 10, available=10)
    with pytest.raises(ValueError, match="x would need about 2 GiB of memory; this machine "
                                         "has 1 GiB available"):
        memory.check_fits("x", 2 * 2**30, available=2**30)
    assert memory.available_bytes() is None or memory.available_bytes() > 0


def test_a_batch_too_large_for_memory_is_refused_before_compiling(monkeypatch):
    from nanogel_jax import simulate

    model = ng.make_model(2, 3)
    batch = ng.stack_states([ng.init_state(model, s) for s in range(4)])
    monkeypatch.setattr(memory, "available_bytes", lambda: 2**16)  # 64 KiB
    before = simulate.trace_count()
    with pytest.raises(ValueError, match=r"a compiled run of this state \([\d.]+ MiB; 10.5 "
                                         r"times that while it runs\) would need about"):
        ng.run(model, batch, ng.Params(), 10)
    assert simulate.trace_count() == before


@pytest.mark.parametrize("text,size", [("123", 123), ("8GiB", 8 * 2**30), ("500MB", 5 * 10**8),
                                       ("2.5e9", 2_500_000_000), (" 64 kib ", 65536)])
def test_parse_size(text, size):
    assert memory.parse_size(text) == size


@pytest.mark.parametrize("text", ["8XB", "-1GiB", "0", "abc", "", "1e999"])
def test_parse_size_refuses_what_is_not_a_size(text):
    with pytest.raises(ValueError, match="memory size"):
        memory.parse_size(text)


def test_batch_that_fits():
    assert memory.batch_that_fits(32, 100, None) == 32  # no limit known
    assert memory.batch_that_fits(32, 100, 3200) == 32
    assert memory.batch_that_fits(32, 100, 3199, multiple=2) == 30  # a multiple of the devices
    assert memory.batch_that_fits(32, 100, 299, multiple=2) == 2
    assert memory.batch_that_fits(32, 100, 150, multiple=2) == 1  # fewer than the devices
    with pytest.raises(ValueError, match="one realisation needs about .* more than the "
                                         "memory budget"):
        memory.batch_that_fits(32, 100, 99)


def test_free_memory_of_the_devices(monkeypatch):
    """CPU devices share the host's available memory; accelerators add their own free
    memory; one that reports no limit leaves it unknown."""
    monkeypatch.setattr(memory, "available_bytes", lambda: 12345)
    assert memory.devices_free_bytes(jax.local_devices()) == 12345

    class Accelerator:
        platform = "gpu"

        def __init__(self, stats):
            self.stats = stats

        def memory_stats(self):
            return self.stats

    two = [Accelerator({"bytes_limit": 1000, "bytes_in_use": 300}),
           Accelerator({"bytes_limit": 2000})]
    assert memory.devices_free_bytes(two) == 700 + 2000
    assert memory.devices_free_bytes([Accelerator(None)]) is None
