r"""Where the members of an ensemble run: devices of this process, and processes.

Two levels, both JAX's own machinery:

* **devices** -- a batch (leading axis ``B``) is laid out over the local devices with
  a one-axis :class:`jax.sharding.Mesh` named ``"batch"`` and
  ``NamedSharding(mesh, PartitionSpec("batch"))``; :func:`~nanogel_jax.simulate.run`
  sees that layout and runs its chunk under :func:`jax.shard_map`, so each device runs
  its own ``B / n_devices`` members as one vmapped batch, with no collective at all
  (members never talk to each other);
* **processes** -- under :func:`jax.distributed.initialize` every process takes the
  contiguous share :math:`[p\,s, (p+1)\,s)`, :math:`s = \lceil N / n_p \rceil`, of the
  ``N`` members, runs it on its own devices, and the results are gathered with
  :func:`jax.experimental.multihost_utils.process_allgather` (all processes take
  part; process 0 writes them).

On the CPU, multi-process collectives need
``jax.config.update("jax_cpu_collectives_implementation", "gloo")`` before
``jax.distributed.initialize``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

BATCH_MESH_AXIS = "batch"  # name of the one mesh axis a batch is laid over


def n_local_devices() -> int:
    """Devices this process lays a batch over."""
    return jax.local_device_count()


def batch_sharding() -> NamedSharding | None:
    """Sharding of a leading batch axis over all local devices (None for one device)."""
    return sharding_for(n_local_devices())


def sharding_for(batch: int) -> NamedSharding | None:
    """Sharding of a batch of ``batch`` members over the most local devices whose number
    divides it (``None``: one device, or no count above 1 divides it)."""
    devices = jax.local_devices()
    k = max(d for d in range(1, len(devices) + 1) if batch % d == 0)
    if k == 1:
        return None
    return NamedSharding(Mesh(np.array(devices[:k]), (BATCH_MESH_AXIS,)),
                         PartitionSpec(BATCH_MESH_AXIS))


def shard_batch(tree, sharding: NamedSharding | None):
    """Place every leaf with a leading batch axis on ``sharding``; scalars are replicated.

    ``sharding=None`` leaves ``tree`` where it is. The batch must be a multiple of the
    number of devices (the ensemble runner pads it).
    """
    if sharding is None:
        return tree
    replicated = NamedSharding(sharding.mesh, PartitionSpec())

    def place(x):
        x = jnp.asarray(x)
        return jax.device_put(x, sharding if x.ndim else replicated)

    return jax.tree_util.tree_map(place, tree)


def process_share(n_members: int) -> tuple[int, int]:
    r"""``(start, size)`` of this process's share: :math:`s = \lceil N / n_p \rceil`
    members from :math:`p\,s` (the last share may hold fewer real members)."""
    size = math.ceil(n_members / jax.process_count())
    return jax.process_index() * size, size


def gather(tree):
    """Concatenate every process's arrays (equal shapes) along axis 0, on all processes."""
    if jax.process_count() == 1:
        return tree
    from jax.experimental import multihost_utils

    return jax.tree_util.tree_map(
        lambda x: np.asarray(multihost_utils.process_allgather(np.asarray(x), tiled=True)), tree
    )


def barrier(name: str) -> None:
    """Wait until every process reaches this point (no-op for one process)."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)
