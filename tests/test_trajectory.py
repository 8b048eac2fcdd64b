"""Trajectory files: extended XYZ frames read back by ASE, GSD frames read back by gsd,
and both by OVITO, hold the node positions, the bonds (GSD) or per-node bond counts
(extended XYZ) of the state and the per-frame values."""

import numpy as np
import pytest

import nanogel_jax as ng
from nanogel_jax.state import bond_counts
from nanogel_jax.trajectory import BOND_TYPES, write, write_extxyz, write_gsd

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


def test_gsd_frames_hold_the_network_with_its_bonds(tmp_path, frames):
    hoomd = pytest.importorskip("gsd.hoomd")
    model, states = frames
    path = write_gsd(tmp_path / "t.gsd", states, [{"strain": 0.0}, {"strain": 0.125}])
    with hoomd.open(path) as back:
        assert len(back) == 2
        for frame, state in zip(back, states, strict=True):
            assert frame.configuration.dimensions == 2
            assert frame.configuration.step == int(state.step)
            xy = np.asarray(state.positions, float).reshape(-1, 2)
            origin = frame.log["nanogel/origin"]
            np.testing.assert_allclose(frame.particles.position[:, :2] + origin, xy,
                                       atol=1e-5)
            half = np.asarray(frame.configuration.box[:2]) / 2
            assert np.all(np.abs(frame.particles.position[:, :2]) < half)
            assert frame.particles.types == ["C", "N"]
            np.testing.assert_array_equal(frame.particles.typeid[:7], [0] + [1] * 6)
            counts = bond_counts(state.bonds)
            n_intra = 12 * 8
            assert frame.bonds.types == list(BOND_TYPES)
            assert frame.bonds.N == n_intra + int(counts["total"])
            typeid = frame.bonds.typeid
            assert (typeid == 0).sum() == n_intra
            assert (typeid == 1).sum() == int(counts["stable"])
            assert (typeid == 2).sum() == int(counts["labile"])
            # every bond joins two nodes a spring's length apart, inter-unit bonds only
            # perimeter nodes of different units
            group = frame.bonds.group
            length = np.linalg.norm(xy[group[:, 0]] - xy[group[:, 1]], axis=1)
            assert np.all(length < 2.0)
            inter = group[typeid > 0]
            assert np.all(inter % 7 != 0) and np.all(inter[:, 0] // 7 != inter[:, 1] // 7)
        assert back[1].log["nanogel/strain"][0] == 0.125


def test_ovito_reads_both_formats(tmp_path, frames):
    ovito_io = pytest.importorskip("ovito.io")
    model, states = frames
    counts = bond_counts(states[1].bonds)
    for suffix in ("extxyz", "gsd"):
        path = write(tmp_path / f"t.{suffix}", states, [{"strain": 0.0}, {"strain": 0.1}])
        pipeline = ovito_io.import_file(str(path))
        assert pipeline.source.num_frames == 2
        data = pipeline.compute(1)
        assert data.particles.count == 8 * 7
        if suffix == "gsd":
            assert data.particles.bonds.count == 12 * 8 + int(counts["total"])
        else:
            assert int(np.sum(data.particles["labile_bonds"])) == 2 * int(counts["labile"])
    with pytest.raises(ValueError, match="suffix must be one of"):
        write(tmp_path / "t.xyz", states)
