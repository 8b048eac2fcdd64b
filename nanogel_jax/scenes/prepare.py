r"""Sample preparation (docs/model.md s.3): equilibrate, assign stable/labile, notch.

1. :func:`~nanogel_jax.model.init_state` bonds every perimeter pair of different units
   closer than :math:`r_c` within the valence cap, all labile (step 1).
2. Equilibrate for ``n_equilibrate`` steps with the full kinetics (rupture and reform)
   and no load: the most stressed bonds break. Default: 100 steps for samples of at
   most 50 units (the smallest, 5x10), 1000 otherwise.
3. Step 2, the types (``nanogel_jax/chemistry.py``). Under ``Model.chemistry="pair"``
   (default) every slot, connected, broken or candidate, is stable with probability
   ``params.P``, from a draw of the pair itself; under ``"any"`` every surviving bond
   becomes stable with probability ``params.P`` and broken bonds and candidates stay
   labile. The equilibration before it runs with every pair labile (as ``"any"``).
4. Optionally notch (default: on for samples of more than 50 units): remove the bonds
   between two neighbouring units of the bottom row at a random column and forbid them
   to reform.

The loading phase then starts at step 0 with a fresh key stream and the prepared
positions as the clamp reference.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .. import cache, candidates, chemistry, simulate
from ..model import Model
from ..params import Params
from ..state import NetworkState

SMALL_SAMPLE_UNITS = 50
_ASSIGN_STREAM = 0x5A5A
_LOAD_STREAM = 0x10AD


def default_equilibration_steps(model: Model) -> int:
    """100 steps for the smallest samples (<= 50 units), 1000 for larger ones."""
    return 100 if model.topology.n_units <= SMALL_SAMPLE_UNITS else 1000


def default_notch(model: Model) -> bool:
    """Larger samples (> 50 units) get a notch."""
    return model.topology.n_units > SMALL_SAMPLE_UNITS


def unloaded(model: Model) -> Model:
    """The model of the equilibration: unloaded (``loading="free"``) and with every pair
    labile (``chemistry="any"``: the types are drawn only after it). Made once per model
    value and cached (``cache``), so preparing realisations of a loaded model, or of
    equal models, compiles the equilibration only once."""
    if model.loading == "free" and model.chemistry == "any":
        return model
    return cache.cached(model, "prepare.unloaded", (),
                        lambda: model.replace(loading="free", chemistry="any"))


def prepare(
    model: Model,
    state: NetworkState,
    params: Params,
    n_equilibrate: int | None = None,
    notch: bool | None = None,
    **run_options,
) -> NetworkState:
    """Prepare one realisation or a batch (see the module docstring); returns the state
    at step 0 of the loading phase."""
    n_eq = default_equilibration_steps(model) if n_equilibrate is None else n_equilibrate
    notch = default_notch(model) if notch is None else bool(notch)
    if n_eq:
        state, _ = simulate.run(unloaded(model), state, params, n_eq, **run_options)
    return finish_preparation(model, state, params, notch)


def finish_preparation(model: Model, state: NetworkState, params: Params, notch: bool):
    """Assign types (``model.chemistry``), notch, and reset the counter/reference for the
    loading phase."""
    cols = model.topology.cols
    batched = jnp.ndim(state.step) == 1

    def finish(st: NetworkState, P):
        bonds = st.bonds
        key = jax.random.fold_in(st.key, _ASSIGN_STREAM)
        load_key = jax.random.fold_in(st.key, _LOAD_STREAM)
        k_type, k_notch = jax.random.split(key)
        draw = jax.random.uniform(k_type, bonds.weight.shape, bonds.weight.dtype)
        bonds = bonds.replace(labile=chemistry.assign_types(
            model.chemistry, bonds, load_key, P, model.topology.n_perimeter, draw))
        notch_units = jnp.array([-1, -1], jnp.int32)
        if notch and cols > 1:
            c = jax.random.randint(k_notch, (), 0, cols - 1, dtype=jnp.int32)
            notch_units = jnp.stack([c, c + 1])  # bottom row: unit index == column
            bonds = candidates.remove_unit_pair(bonds, c, c + 1)
        return st.replace(
            bonds=bonds, notch=notch_units, step=jnp.zeros_like(st.step),
            reference=st.positions, key=load_key,
        )

    P = params.P
    key = (notch, batched, jnp.ndim(P) > 0)
    fn = cache.cached(model, "prepare.finish", key, lambda: jax.jit(
        jax.vmap(finish, in_axes=(0, 0 if jnp.ndim(P) else None)) if batched else finish))
    return fn(state, P)
