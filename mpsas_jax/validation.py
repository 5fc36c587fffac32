"""Validation measures against exact solutions and experiments (``docs/validation.md``).

* shock tubes: L1 errors of density, velocity and pressure against the exact Riemann solution,
  shock and contact positions, overshoot behind the shock, the pressure blip at the contact, the
  velocity's ringing between contact and shock and the pre-heating ahead of the shock;
* dam break: surge front ``Z(t)`` and its mean relative deviation from Martin & Moyce (1952);
* hydrostatic tank: bottom pressure against ``rho g H``;
* liquid noise: the pressure noise (each particle's pressure against its neighbours' mean), the
  share of isolated fluid particles, the kinetic energy and the mean number density of the fluid;
* liquid at a finite sound speed: the compression front that runs up a column when gravity
  starts, against ``c``.
"""

from __future__ import annotations

import csv
from importlib import resources

import numpy as np

from .riemann import sample, wave_positions
from .state import FLUID, WALL

__all__ = [
    "martin_moyce",
    "shock_tube_errors",
    "plateau_velocity",
    "blend_shift",
    "contact_pressure_error",
    "preheating_extent",
    "dam_break_front",
    "front_deviation",
    "front_start_delay",
    "bottom_pressure",
    "hydrostatic_bottom_pressure",
    "surface_flags",
    "pressure_deviations",
    "pressure_noise",
    "isolated_fraction",
    "far_wall_probe",
    "kinetic_energy",
    "mean_number_density",
    "compression_front_arrivals",
    "compression_front_speed",
]


def martin_moyce() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Martin & Moyce (1952) surge-front data: series -> ``(T, Z/a)`` arrays."""
    text = resources.files("mpsas_jax").joinpath("data/martin_moyce_1952.csv").read_text()
    rows = [r for r in text.splitlines() if r and not r.startswith("#")]
    out: dict[str, list] = {}
    for rec in csv.DictReader(rows):
        out.setdefault(rec["series"], []).append((float(rec["T"]), float(rec["Z_over_a"])))
    return {k: (np.array([t for t, _ in v]), np.array([z for _, z in v])) for k, v in out.items()}


def shock_tube_errors(state, scene, t=None) -> dict:
    """L1 errors (mean over fluid particles) and wave diagnostics of a shock-tube state."""
    prob = scene.reference
    t = float(np.asarray(state.time)) if t is None else float(t)
    fluid = _tube_mask(state, scene)
    x = np.asarray(state.position)[fluid, 0]
    rho = np.asarray(state.density)[fluid]
    u = np.asarray(state.velocity)[fluid, 0]
    p = np.asarray(state.pressure)[fluid]
    re, ue, pe = sample(prob, x, t)
    waves = wave_positions(prob, t)
    out = {
        "l1_density": float(np.mean(np.abs(rho - re))),
        "l1_velocity": float(np.mean(np.abs(u - ue))),
        "l1_pressure": float(np.mean(np.abs(p - pe))),
        "exact_waves": {k: float(v) for k, v in waves.items()},
    }
    if "contact" in waves:
        # the contact: the particle boundary between the two initial sides (exact in a
        # Lagrangian method), taken as the mean of the last left and first right particle
        x0_all = np.asarray(scene.state.position)[:, 0]
        left_side = (x0_all < prob.x0)[fluid]
        if left_side.any() and (~left_side).any():
            xc = 0.5 * (np.max(x[left_side]) + np.min(x[~left_side]))
            out["contact_measured"] = float(xc)
            out["contact_error"] = float(xc - waves["contact"] - blend_shift(scene, t))
    if "right_shock" in waves and "contact" in waves:
        # overshoot behind the right shock: max rho between contact and shock over rho*_R
        rho_star_r = float(sample(prob, np.array([waves["right_shock"] - 1e-9]), t)[0][0])
        l0 = scene.config.l0
        band = (x > waves["contact"] + 3 * l0) & (x < waves["right_shock"] + 3 * l0)
        if band.any():
            out["overshoot"] = float(np.max(rho[band]) / rho_star_r - 1.0)
    for side in ("right_shock", "left_shock"):
        if side in waves:
            xs = waves[side]
            ps, _ = prob.star()
            # the measured shock: where the pressure crosses the mid value between the star
            # pressure and the undisturbed one, searched near the exact position
            p_far = prob.right[2] if side == "right_shock" else prob.left[2]
            mid = 0.5 * (ps + p_far)
            order = np.argsort(x)
            xo, po = x[order], p[order]
            win = np.abs(xo - xs) < 0.15 * (prob.x_range[1] - prob.x_range[0])
            if win.sum() > 2:
                xw, pw = xo[win], po[win]
                s = np.sign(pw - mid)
                k = np.where(np.diff(s) != 0)[0]
                if k.size:
                    kk = k[-1] if side == "right_shock" else k[0]
                    x_meas = xw[kk] + (mid - pw[kk]) * (xw[kk + 1] - xw[kk]) / (pw[kk + 1] - pw[kk])
                    out[f"{side}_measured"] = float(x_meas)
                    out[f"{side}_error"] = float(x_meas - xs)
    return out


def blend_shift(scene, t=None) -> float:
    """Where a start blended over ``s`` spacings puts the contact, relative to the exact one.

    The blend ``rho_L + (rho_R - rho_L)(1 + tanh((x - x0)/(s dx)))/2`` takes
    ``D = (rho_L - rho_R) s dx ln2 / 2`` of mass per unit height from the gas left of ``x0``
    (``int_{-inf}^0 (1 + tanh(x/w))/2 dx = w ln2/2``), so the particles that start left of
    ``x0`` end ``D / rho*_L`` short of the exact contact, ``rho*_L`` the density just left of
    it. 0 for a sharp start."""
    prob = scene.reference
    s = float(scene.options.get("smoothing", 0.0))
    if s == 0.0:
        return 0.0
    t = float(np.asarray(scene.state.time)) if t is None else float(t)
    n, length = scene.options["resolution"], prob.x_range[1] - prob.x_range[0]
    if scene.options.get("dim", 2) == 3:  # the duct's planes, nearest neighbours sqrt(2) h
        dx = np.sqrt(2.0) * length / max(int(round(np.sqrt(2.0) * n)), 2)
    else:
        dx = length / n
    xc = wave_positions(prob, max(t, 1e-12))["contact"]
    rho_star_l = float(sample(prob, np.array([xc - 1e-9]), max(t, 1e-12))[0][0])
    return -(prob.left[0] - prob.right[0]) * s * dx * np.log(2.0) / (2.0 * rho_star_l)


def _tube_mask(state, scene):
    """The gas inside the tube's range (inflow gas still upstream of it is not part of the
    problem's domain)."""
    x = np.asarray(state.position)[:, 0]
    lo, hi = scene.reference.x_range
    return (np.asarray(state.kind) == FLUID) & (x >= lo) & (x <= hi)


def _tube_dx(scene) -> float:
    """The tube's lattice spacing along it, ``(x_max - x_min)/resolution``."""
    lo, hi = scene.reference.x_range
    return (hi - lo) / scene.options["resolution"]


def _tube_fluid(state, scene):
    """Positions, specific energies and pressures of the gas inside the tube's range."""
    fluid = _tube_mask(state, scene)
    x = np.asarray(state.position)[fluid, 0]
    return x, np.asarray(state.energy)[fluid], np.asarray(state.pressure)[fluid]


def contact_pressure_error(state, scene, spacings: float = 3.0) -> float:
    """``max |P - p*| / p*`` over the gas within ``spacings`` lattice spacings (``dx`` along
    the tube) of the exact contact: the pressure blip a contact leaves in a particle method
    (``p*`` is continuous there)."""
    prob = scene.reference
    t = float(np.asarray(state.time))
    x, _, p = _tube_fluid(state, scene)
    dx = _tube_dx(scene)
    near = np.abs(x - wave_positions(prob, t)["contact"]) <= spacings * dx
    p_star = prob.star()[0]
    return float(np.max(np.abs(p[near] - p_star)) / p_star) if near.any() else float("nan")


def plateau_velocity(state, scene, spacings: float = 3.0) -> tuple[float, float]:
    """The velocity's ringing between the contact and the right-moving shock, where the exact
    velocity is the constant ``u*``: ``(max u / u*, std(u) / u*)`` over the gas more than
    ``spacings`` lattice spacings (``dx`` along the tube) inside both waves (a problem whose
    gas there moves right, ``u* > 0``, as in Sod's)."""
    prob = scene.reference
    t = float(np.asarray(state.time))
    waves = wave_positions(prob, t)
    if "right_shock" not in waves:
        raise ValueError(f"{prob.name!r} has no right-moving shock (its waves: {sorted(waves)})")
    u_star = prob.star()[1]
    if not u_star > 0:
        raise ValueError(
            f"plateau_velocity measures the ringing relative to u* > 0; {prob.name!r} has "
            f"u* = {u_star:g}: compare its velocity with riemann.sample instead"
        )
    dx = _tube_dx(scene)
    fluid = _tube_mask(state, scene)
    x = np.asarray(state.position)[fluid, 0]
    u = np.asarray(state.velocity)[fluid, 0]
    band = (x > waves["contact"] + spacings * dx) & (x < waves["right_shock"] - spacings * dx)
    if not band.any():
        raise ValueError(
            f"no gas lies {spacings} spacings inside both the contact and the shock at t = {t}; "
            "run longer or at a finer resolution"
        )
    return float(u[band].max() / u_star), float(u[band].std() / u_star)


def preheating_extent(state, scene, level: float = 1.01) -> float:
    """How far beyond the exact right-moving shock the gas is heated: the largest
    ``x - x_shock`` where ``e > level e_R`` (0 if nowhere), ``e_R`` the undisturbed right
    state's specific energy."""
    prob = scene.reference
    t = float(np.asarray(state.time))
    x, e, _ = _tube_fluid(state, scene)
    rho_r, _, p_r = prob.right
    e_r = p_r / ((prob.gamma - 1.0) * rho_r)
    waves = wave_positions(prob, t)
    if "right_shock" not in waves:
        raise ValueError(f"{prob.name!r} has no right-moving shock (its waves: {sorted(waves)})")
    x_shock = waves["right_shock"]
    ahead = (x > x_shock) & (e > level * e_r)
    return float(np.max(x[ahead] - x_shock)) if ahead.any() else 0.0


def dam_break_front(state_or_frame, scene, min_neighbours: int = 0) -> float:
    """Surge front ``Z``: largest ``x`` of fluid particles from the back wall, plus the
    scene's ``reference.front_offset`` (the outermost particle's distance from the column face at
    the start: ``dx/4`` on the hexagonal lattice, ``l0/2`` on the square one).

    ``min_neighbours = 0`` is the standard measure (every fluid particle counts, so one droplet
    thrown ahead sets the front). With ``min_neighbours = k`` only particles with at least ``k``
    fluid neighbours within ``2.1 l0`` count: the leading edge of the connected water body (a
    particle inside a continuous film one particle thick has 4), closer to what a photograph
    of the surge measures. Reported beside the default, never instead of it.
    """
    fluid = np.asarray(state_or_frame.kind) == FLUID
    x = np.asarray(state_or_frame.position)[fluid]
    l0 = scene.config.l0
    if min_neighbours > 0:
        # neighbour counts on a cell grid (no O(N^2) memory)
        import itertools
        from collections import defaultdict

        cells = np.floor(x / (2.1 * l0)).astype(np.int64)
        count = np.zeros(len(x), np.int64)
        members = defaultdict(list)
        for k, c in enumerate(map(tuple, cells)):
            members[c].append(k)
        r2 = (2.1 * l0) ** 2
        offsets = list(itertools.product((-1, 0, 1), repeat=x.shape[1]))
        for cell, idx in members.items():
            near = [
                j
                for off in offsets
                for j in members.get(tuple(c + o for c, o in zip(cell, off, strict=True)), ())
            ]
            a, b = x[idx], x[near]
            d2 = np.sum((a[:, None, :] - b[None, :, :]) ** 2, -1)
            count[idx] = np.sum((d2 < r2) & (d2 > 0), axis=1)
        x = x[count >= min_neighbours]
        if x.size == 0:
            return float("nan")
    return float(x[:, 0].max() + scene.reference.front_offset)


def dam_break_front_errors(frames, scene) -> dict:
    """Both front measures of a run's frames against Martin & Moyce (1952).

    Returns ``times`` and ``fronts`` (the largest-x measure, :func:`dam_break_front`), and
    ``front_deviation`` / ``front_signed_deviation`` (of that measure) and
    ``front_deviation_connected`` (the connected water, ``min_neighbours = 4``), each the
    :func:`front_deviation` of the series, plus its ``points``.
    """
    times = np.array([f.time for f in frames])
    fronts = np.array([dam_break_front(f, scene) for f in frames])
    connected = np.array([dam_break_front(f, scene, min_neighbours=4) for f in frames])
    dev = front_deviation(times, fronts, scene.reference)
    dev_c = front_deviation(times, connected, scene.reference)
    return {
        "times": times,
        "fronts": fronts,
        "front_deviation": dev["mean_relative_deviation"],
        "front_signed_deviation": dev["mean_signed_deviation"],
        "front_deviation_connected": dev_c["mean_relative_deviation"],
        "points": dev["points"],
    }


def front_deviation(times, fronts, reference, delay=0.0) -> dict:
    """Mean relative deviation of ``Z/a`` from Martin & Moyce before the front hits the wall.

    The simulated front is interpolated at each experimental ``T`` with ``Z/a`` below the far
    wall (``tank_width / a``); the measure is ``mean |Z_sim - Z_exp| / Z_exp`` over them.
    ``delay`` (in ``T``) compares ``Z_sim(T - delay)`` at the same points instead: the
    experiment's clock started ``delay`` before the column was free (see
    :func:`front_start_delay`).
    """
    a, g = reference.a, reference.g
    T = np.asarray(times) * np.sqrt(2 * g / a)
    Z = np.asarray(fronts) / a
    wall = reference.tank_width / a
    devs, points = [], []
    for series, (Te, Ze) in martin_moyce().items():
        for te, ze in zip(Te, Ze):
            if ze < wall and T.min() <= te <= T.max():
                zs = float(np.interp(te - delay, T, Z))
                devs.append((zs - ze) / ze)
                points.append(dict(series=series, T=float(te), Z_exp=float(ze), Z_sim=zs))
    devs = np.asarray(devs)
    return {
        "mean_relative_deviation": float(np.mean(np.abs(devs))) if devs.size else float("nan"),
        "mean_signed_deviation": float(np.mean(devs)) if devs.size else float("nan"),
        "points": points,
    }


def front_start_delay(times, fronts, reference, delays=None) -> dict:
    """The start delay that brings a simulated front closest to Martin & Moyce: a diagnostic.

    Over ``delays`` (in ``T = t sqrt(2g/a)``; default 0 to 0.5 in steps of 0.0025) the
    :func:`front_deviation` of ``Z_sim(T - delay)``; returns the ``delay`` of the smallest
    mean relative deviation and that ``deviation`` (with the deviation at no delay,
    ``undelayed``). If a single delay leaves a small deviation at every point, the model's
    front has the experiment's shape and its distance from the data is a shift of the time
    origin (how the column was released), not of the flow after it. It is never applied to a
    validation figure.
    """
    delays = np.arange(0.0, 0.5 + 1e-12, 0.0025) if delays is None else np.asarray(delays)
    devs = [front_deviation(times, fronts, reference, d)["mean_relative_deviation"] for d in delays]
    k = int(np.nanargmin(devs))
    return {
        "delay": float(delays[k]),
        "deviation": float(devs[k]),
        "undelayed": front_deviation(times, fronts, reference)["mean_relative_deviation"],
    }


def _bottom(state_or_frame, scene, layer):
    fluid = np.asarray(state_or_frame.kind) == FLUID
    y = np.asarray(state_or_frame.position)[:, 1]
    return fluid & (y < layer * scene.config.l0), y


def bottom_pressure(state_or_frame, scene, layer: float = 1.0) -> float:
    """Mean pressure of fluid particles within ``layer * l0`` of the floor (``y = 0``)."""
    sel, _ = _bottom(state_or_frame, scene, layer)
    return float(np.asarray(state_or_frame.pressure)[sel].mean())


def hydrostatic_bottom_pressure(state_or_frame, scene, layer: float = 1.0) -> float:
    """``rho g (H - y_b)``: the hydrostatic pressure at ``y_b``, the mean height of the
    particles :func:`bottom_pressure` averages (``H`` the water depth, the top row plus half a
    row spacing above the floor: ``scene.reference.depth``)."""
    sel, y = _bottom(state_or_frame, scene, layer)
    ref = scene.reference
    return float(ref.rho * ref.g * (ref.depth - y[sel].mean()))


def surface_flags(state_or_frame, scene) -> np.ndarray:
    """``(N,)`` bool: the particles :class:`~mpsas_jax.effects.FreeSurface` would hold at
    ``p = 0`` in this state (its own test, :meth:`~mpsas_jax.effects.FreeSurface.flags`, with
    the scene's thresholds, or the defaults if the scene has none)."""
    import jax.numpy as jnp

    from . import operators as ops
    from .effects import FreeSurface
    from .neighbors import build_pairs
    from .rollout import neighbor_search

    config = scene.config
    fs = config.get(FreeSurface) or FreeSurface()
    pos = jnp.asarray(state_or_frame.position)
    nbrs = neighbor_search(config, scene.domain).allocate(pos)
    pairs = build_pairs(pos, nbrs.idx, scene.domain)
    w = ops.pair_weights(pairs, config.re_density * config.l0)
    return np.asarray(fs.flags(config, w, jnp.asarray(state_or_frame.kind)))


def _fluid_neighbour_pairs(state_or_frame, scene, radius):
    """Fluid positions and the index pairs ``(i, j)`` of fluid particles closer than
    ``radius * l0`` (both orders)."""
    from scipy.spatial import cKDTree

    fluid = np.asarray(state_or_frame.kind) == FLUID
    x = np.asarray(state_or_frame.position, np.float64)[fluid]
    ij = cKDTree(x).query_pairs(radius * scene.config.l0, output_type="ndarray")
    ij = np.concatenate([ij, ij[:, ::-1]]) if len(ij) else np.zeros((0, 2), int)
    return fluid, x, ij


def pressure_deviations(state_or_frame, scene, radius: float = 2.1) -> np.ndarray:
    """``P_i - mean_j P_j`` for every fluid particle ``i``, the mean taken unweighted over its
    fluid neighbours within ``radius * l0`` (free-surface particles included); NaN for a
    particle without one. On a smooth field this is a second-order quantity (0 for a linear
    field inside the fluid); particle-scale noise shows at full size."""
    fluid, _, ij = _fluid_neighbour_pairs(state_or_frame, scene, radius)
    p = np.asarray(state_or_frame.pressure, np.float64)[fluid]
    count = np.bincount(ij[:, 0], minlength=len(p))
    total = np.bincount(ij[:, 0], weights=p[ij[:, 1]], minlength=len(p))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, p - total / np.where(count > 0, count, 1), np.nan)


def pressure_noise(state_or_frame, scene, radius: float = 2.1) -> float:
    """The RMS of :func:`pressure_deviations` over the fluid particles that have a fluid
    neighbour (in the state's pressure units, Pa for a liquid)."""
    d = pressure_deviations(state_or_frame, scene, radius)
    return float(np.sqrt(np.nanmean(d**2)))


def far_wall_probe(scene, height: float = 0.2) -> int:
    """Index of the dam break's far-wall particle in the wall's first layer (within ``l0``
    beyond the tank's width) nearest to ``height a`` above the floor: the wall point whose
    pressure history records the impact (``experiments/impact_history.py``)."""
    ref, x0 = scene.reference, np.asarray(scene.state.position)
    kind = np.asarray(scene.state.kind)
    far = (
        (kind == WALL) & (x0[:, 0] > ref.tank_width) & (x0[:, 0] < ref.tank_width + scene.config.l0)
    )
    if not far.any():
        raise ValueError("far_wall_probe needs a dam-break scene: no wall beyond its tank width")
    return int(np.flatnonzero(far)[np.argmin(np.abs(x0[far, 1] - height * ref.a))])


def isolated_fraction(state_or_frame, scene, radius: float = 2.0) -> float:
    """The share of fluid particles with no fluid neighbour within ``radius * l0``."""
    fluid, x, ij = _fluid_neighbour_pairs(state_or_frame, scene, radius)
    has = np.bincount(ij[:, 0], minlength=len(x)) > 0
    return float(1.0 - has.mean())


def kinetic_energy(state_or_frame, scene) -> float:
    """``sum_i m_i |u_i|^2 / 2`` over the fluid particles (the masses are the scene's, which a
    run does not change)."""
    fluid = np.asarray(state_or_frame.kind) == FLUID
    u = np.asarray(state_or_frame.velocity, np.float64)[fluid]
    m = np.asarray(scene.state.mass, np.float64)[fluid]
    return float(0.5 * np.sum(m * np.sum(u * u, -1)))


def mean_number_density(state_or_frame, scene) -> float:
    """The fluid's mean MPS number density over ``n0``, ``<sum_j w(r_ij)>_fluid / n0`` with
    ``w = r_e/r - 1`` at the scene's ``r_e`` (Koshizuka & Oka 1996), every neighbour counted as
    the solver counts it (walls and periodic images included). A liquid that gains volume
    shows a mean below 1."""
    import jax.numpy as jnp

    from . import operators as ops
    from .neighbors import build_pairs
    from .rollout import neighbor_search

    c = scene.config
    pos = jnp.asarray(state_or_frame.position)
    idx = neighbor_search(c, scene.domain).allocate(pos).idx
    w = ops.pair_weights(build_pairs(pos, idx, scene.domain), c.re_density * c.l0)
    fluid = np.asarray(state_or_frame.kind) == FLUID
    return float(np.asarray(ops.number_density(w))[fluid].mean() / c.n0)


def compression_front_arrivals(frames, scene, heights, level: float = 0.1) -> np.ndarray:
    """Arrival times of the compression that runs up a resting column when gravity starts.

    A column of liquid at rest and at ``p = 0`` starts to fall at ``t = 0``; the floor stops
    it, and behind the front that runs up at the sound speed ``c`` the pressure is
    ``p = rho g (c t - y)`` (linear acoustics), so a fixed level ``rho g level H`` reaches
    height ``y`` at ``t = (y + level H)/c``: the arrivals lie on a line of slope ``1/c``.
    Each arrival is the first time the mean pressure of the fluid particles within half a
    spacing of ``heights * H`` (their starting heights), in the middle half of the tank,
    reaches that level, interpolated between frames; NaN where it does not within the
    frames.
    """
    ref = scene.reference
    x0 = np.asarray(scene.state.position)
    fluid = np.asarray(scene.state.kind) == FLUID
    inner = fluid & (np.abs(x0[:, 0] - ref.width / 2) < ref.width / 4)
    t = np.array([float(f.time) for f in frames])
    out = []
    for h in np.atleast_1d(heights):
        sel = inner & (np.abs(x0[:, 1] - h * ref.depth) < 0.5 * scene.config.l0)
        if not sel.any():
            raise ValueError(
                f"no fluid particle starts within half a spacing of {h} H; give heights "
                "between the bottom and the top row"
            )
        p = np.array([np.asarray(f.pressure)[sel].mean() for f in frames])
        p = p / (ref.rho * ref.g * level * ref.depth)
        if not (p >= 1.0).any() or p[0] >= 1.0:
            out.append(float("nan"))
            continue
        k = int(np.argmax(p >= 1.0))
        out.append(float(t[k - 1] + (1.0 - p[k - 1]) * (t[k] - t[k - 1]) / (p[k] - p[k - 1])))
    return np.array(out)


def compression_front_speed(frames, scene, heights=(0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)):
    """The speed of that front: the slope of a straight line through the heights against
    :func:`compression_front_arrivals` (those reached)."""
    arrival = compression_front_arrivals(frames, scene, heights)
    y = np.asarray(heights) * scene.reference.depth
    ok = np.isfinite(arrival)
    if ok.sum() < 2:
        raise ValueError(
            "the front reached fewer than two of the heights; run the column for longer "
            "(about 0.9 H/c) or lower the heights"
        )
    return float(np.polyfit(arrival[ok], y[ok], 1)[0])
