import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import lattice

import mpsas_jax as m
from mpsas_jax.neighbors import Domain, NeighborSearch, build_pairs


def _pair_set(idx, n):
    idx = np.asarray(idx)
    return {(i, int(j)) for i in range(n) for j in idx[i] if j < n}


@pytest.mark.parametrize("periodic", [(False, False), (False, True)])
def test_neighbor_list_matches_brute_force(periodic):
    pts = lattice(2, 14, l0=0.1, jitter=0.3, seed=4) + 0.5
    box = (2.5, 1.4 + 1e-9) if periodic[1] else (2.5, 2.5)
    pts[:, 1] = np.mod(pts[:, 1], box[1]) if periodic[1] else pts[:, 1]
    dom = Domain(box=box, periodic=periodic)
    cutoff = 0.31
    search = NeighborSearch(domain=dom, cutoff=cutoff, skin=0.0)
    x = jnp.asarray(pts)
    nbrs = search.allocate(x)
    got = _pair_set(nbrs.idx, len(pts))
    d = np.asarray(dom.displacement(x[None, :, :], x[:, None, :]))
    r = np.sqrt((d**2).sum(-1))
    ref = {(i, j) for i in range(len(pts)) for j in range(len(pts)) if i != j and r[i, j] < cutoff}
    assert ref <= got  # every true pair is listed
    pairs = build_pairs(x, nbrs.idx, dom)
    listed_close = int(np.sum(np.asarray(pairs.valid) & (np.asarray(pairs.r2) < cutoff**2)))
    assert listed_close == len(ref)


def test_overflow_sets_flag_inside_jit():
    pts = lattice(2, 10, l0=0.1) + 0.5
    dom = Domain(box=(2.0, 2.0), periodic=(False, False))
    search = NeighborSearch(domain=dom, cutoff=0.21, skin=0.0, capacity_multiplier=1.0)
    nbrs = search.allocate(jnp.asarray(pts))
    squeezed = jnp.asarray(0.5 + (pts - 0.5) * 0.5)  # compress by 2: more neighbours

    @jax.jit
    def upd(x, nb):
        return search.update(x, nb)

    assert bool(search.overflowed(upd(squeezed, nbrs)))
    assert not bool(search.overflowed(upd(jnp.asarray(pts), nbrs)))


def test_overflow_reallocation_reproduces_ample_capacity_run():
    """Colliding flows compress the gas: a tight list overflows, is reallocated and the chunk
    is redone; the result equals a run that started with ample capacity. Float64 only: the
    overflow check and the reallocation are host logic on integer capacities, which the
    dtype does not enter."""
    dtype = np.float64
    scene = m.scenes.shock_tube(left=(1.0, 1.0, 1.0), right=(1.0, -1.0, 1.0), resolution=60)
    tight = scene.replace(config=scene.config.replace(capacity_multiplier=1.0, chunk_steps=10))
    ample = scene.replace(config=scene.config.replace(capacity_multiplier=3.0, chunk_steps=10))
    # to t = 0.05 (29 steps): two reallocations, and the gas is compressed to 2.07
    r_t = m.simulate(tight, 0.05, dtype=dtype)
    r_a = m.simulate(ample, 0.05, dtype=dtype)
    assert r_t.stats["reallocations"] >= 1
    assert r_a.stats["reallocations"] == 0
    assert r_t.stats["steps"] == r_a.stats["steps"]
    # Same pairs, same arithmetic order; only the number of zero padding slots differs, which
    # can change XLA's reduction tree, hence a few ulps rather than bitwise.
    # the logic, to round-off (2e-14 measured); a wrong reallocation (a missed pair) changes
    # the state by O(1e-2)
    tol = 1e-12
    for f in ("position", "velocity", "density", "pressure"):
        np.testing.assert_allclose(getattr(r_t.state, f), getattr(r_a.state, f), rtol=tol, atol=tol)
    assert float(r_t.state.density.max()) > 1.5  # it did compress


@pytest.mark.parametrize("periodic", [True, False])
def test_thin_strip_is_searched_by_cells_with_the_brute_force_pairs(periodic, monkeypatch):
    """A strip thinner than three cells of ``cutoff + skin`` (jax-md would compare all
    ``N^2`` pairs) is binned on a search box padded to three cells across: the list holds
    exactly the pairs within ``cutoff + skin`` (the list's radius), across the periodic seam
    too, and the work per particle does not grow with the strip's length."""
    from mpsas_jax import neighbors

    cutoff, skin = 3.1, 0.3
    small = NeighborSearch(
        domain=m.Domain(box=(60.0, 10.0), periodic=(False, periodic)), cutoff=cutoff, skin=skin
    )
    assert not small.pads(neighbors.PAD_MIN_PARTICLES) and small.pads(
        neighbors.PAD_MIN_PARTICLES + 1
    )
    monkeypatch.setattr(neighbors, "PAD_MIN_PARTICLES", 0)  # pad these small strips too
    counts = []
    for length in (68.0, 272.0):  # 20 and 80 cells of cutoff + skin = 3.4: equal cell sides
        dom = m.Domain(box=(length, 10.0), periodic=(False, periodic))
        search = NeighborSearch(domain=dom, cutoff=cutoff, skin=skin)
        assert search.search_box[0] == length and search.search_box[1] > 3 * search.cell
        xs, ys = np.meshgrid(np.arange(0.5, length), np.arange(0.5, 10.0), indexing="ij")
        rng = np.random.default_rng(3)
        pts = np.stack([xs.ravel(), ys.ravel()], -1) + rng.uniform(-0.3, 0.3, (xs.size, 2))
        pts[:, 1] = np.mod(pts[:, 1], 10.0)
        x = jnp.asarray(pts)
        nbrs = search.allocate(x)
        assert nbrs.cell_list_fn is not None  # binned, not all pairs
        got = _pair_set(nbrs.idx, len(pts))
        d = np.asarray(jax.vmap(jax.vmap(dom.displacement, (None, 0)), (0, None))(x, x))
        r = np.sqrt((d**2).sum(-1))
        n = len(pts)
        ref = {(i, j) for i in range(n) for j in range(n) if i != j and r[i, j] < cutoff + skin}
        assert got == ref
        if periodic:  # pairs across the seam y = 0 / y = 10 are found
            assert any(abs(pts[i, 1] - pts[j, 1]) > 5 for i, j in got)
        counts.append(int(nbrs.cell_list_capacity))
    assert counts[0] == counts[1]  # candidates per particle: the same for a 4x longer strip


def test_periodic_side_shorter_than_two_interaction_radii_is_refused():
    """Within ``cutoff`` of a particle two images of one neighbour fit once the periodic side is
    under ``2 cutoff``; the minimum image would count one. A side of exactly ``2 cutoff``
    (skin or not) is accepted."""
    with pytest.raises(ValueError, match="shorter than twice the interaction radius"):
        NeighborSearch(
            domain=m.Domain(box=(50.0, 5.5), periodic=(False, True)), cutoff=2.8, skin=0.3
        )
    NeighborSearch(domain=m.Domain(box=(50.0, 5.6), periodic=(False, True)), cutoff=2.8, skin=0.3)


@pytest.mark.parametrize("dim", [2, 3])
def test_list_holds_every_pair_within_cutoff_until_a_particle_moves_half_the_skin(dim):
    """The list holds the pairs within ``cutoff + skin`` at its build, no more (every slot costs
    work in every operator), and stays complete while no particle has moved ``skin / 2``: each
    particle moved just under ``skin / 2``, in random directions, and the pairs within ``cutoff``
    now are all listed without a rebuild. One move past ``skin / 2`` triggers a rebuild."""
    cutoff, skin = 0.31, 0.03
    pts = lattice(dim, 12 if dim == 2 else 7, l0=0.1, jitter=0.2, seed=5) + 0.5
    dom = Domain(box=(2.0,) * dim, periodic=(False,) * dim)
    search = NeighborSearch(domain=dom, cutoff=cutoff, skin=skin)
    x = jnp.asarray(pts)
    nbrs = search.allocate(x)
    r0 = np.sqrt(np.asarray(build_pairs(x, nbrs.idx, dom).r2))
    valid = np.asarray(nbrs.idx) < len(pts)
    assert r0[valid].max() < cutoff + skin  # the list's radius: cutoff + skin, not wider
    rng = np.random.default_rng(6)
    step = rng.normal(size=pts.shape)
    step *= 0.499 * skin / np.linalg.norm(step, axis=1, keepdims=True)
    moved = jnp.asarray(pts + step)
    upd = jax.jit(search.update)(moved, nbrs)
    assert np.array_equal(np.asarray(upd.reference_position), np.asarray(nbrs.reference_position))
    got = _pair_set(upd.idx, len(pts))
    d = np.asarray(moved[None, :, :] - moved[:, None, :])
    r = np.sqrt((d**2).sum(-1))
    n = len(pts)
    ref = {(i, j) for i in range(n) for j in range(n) if i != j and r[i, j] < cutoff}
    assert ref <= got
    # a pair at the list's edge can close by up to skin: some pair now within the cutoff was
    # farther than the cutoff at the build, so a list of radius cutoff alone would miss it
    assert any(r0[i][list(np.asarray(nbrs.idx)[i]).index(j)] > cutoff for i, j in ref)
    far = moved.at[0].add(jnp.asarray([0.51 * skin] + [0.0] * (dim - 1)))
    rebuilt = jax.jit(search.update)(far, nbrs)
    assert not np.array_equal(
        np.asarray(rebuilt.reference_position), np.asarray(nbrs.reference_position)
    )
