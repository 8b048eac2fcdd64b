"""Trajectory files: extended XYZ frames read back by ASE hold the node positions, the
per-node bond counts of the state and the per-frame values."""

import numpy as np
import pytest

import nanogel_jax as ng
from nanogel_jax.state import bond_counts
from nanogel_jax.trajectory import write_extxyz

ase_io = pytest.importorskip("ase.io")


@pytest.fixture(scope="module")
def frames():
    model = ng.make_model(2, 4, loading="stress")
    params = ng.Params(P=0.5, stress=0.02)
    state = ng.prepare(model, ng.init_state(model, 3), params, n_equilibrate=50)
    later, _ = ng.run(model, state, params, 300)
    return model, [state, later]


def test_frames_read_back_with_positions_counts_and_info(tmp_path, frames):
    model, states = frames
    path = write_extxyz(tmp_path / "t.extxyz", states, [{"strain": 0.0, "seed": 3},
                                                        {"strain": 0.125, "seed": 3}])
    back = ase_io.read(path, index=":")
    assert len(back) == 2
    for atoms, state in zip(back, states, strict=True):
        xy = np.asarray(state.positions, float).reshape(-1, 2)
        np.testing.assert_allclose(atoms.positions[:, :2], xy, atol=1e-7)
        assert np.all(atoms.positions[:, 2] == 0)
        assert list(atoms.get_chemical_symbols()[:7]) == ["C"] + ["N"] * 6
        np.testing.assert_array_equal(atoms.arrays["unit"], np.repeat(np.arange(8), 7))
        counts = bond_counts(state.bonds)
        # every connected bond counted at both of its ends, never at a unit centre
        assert atoms.arrays["stable_bonds"].sum() == 2 * int(counts["stable"])
        assert atoms.arrays["labile_bonds"].sum() == 2 * int(counts["labile"])
        assert atoms.arrays["labile_bonds"][::7].sum() == 0
        assert atoms.info["step"] == int(state.step) and atoms.info["seed"] == 3
    assert back[1].info["strain"] == 0.125 and int(bond_counts(states[0].bonds)["total"]) > 0


def test_a_batch_or_mixed_samples_are_refused(tmp_path, frames):
    model, states = frames
    with pytest.raises(ValueError, match="one realisation"):
        write_extxyz(tmp_path / "b.extxyz", [ng.stack_states(states)])
    other = ng.init_state(ng.make_model(2, 3), 0)
    with pytest.raises(ValueError, match="of one sample"):
        write_extxyz(tmp_path / "m.extxyz", [states[0], other])
    with pytest.raises(ValueError, match="one dict per state"):
        write_extxyz(tmp_path / "i.extxyz", states, [{}])
