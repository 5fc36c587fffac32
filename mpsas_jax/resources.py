"""Up-front memory estimate: refuse a run that cannot fit before anything is built or compiled.

The dominant arrays of a step are per pair: ``N`` particles times ``K`` neighbour slots, with
``K ~ capacity_multiplier * (volume of the cutoff+skin ball) / l0^d``. The estimate counts the
pair table (``r_ij``, weights of three radii, the material's own kernel, correction scales,
gathers) and the per-particle state. It is a planning figure, used only to stop hopeless runs
with a clear message: against XLA's compiled memory analysis of a chunk it is 2.4x high for the
default dam break (29 vs 12 MiB) and 2.2x low for the default shock tube (25 vs 55 MiB).
"""

from __future__ import annotations

import math
import os

__all__ = ["estimate_bytes", "available_bytes", "check_memory"]

#: float arrays of shape (N, K) alive at the peak of a step (pairs, weights, gathers, CG)
PAIR_ARRAYS = 40
#: float arrays of shape (N,) or (N, d) per particle (state, context, CG vectors)
PARTICLE_ARRAYS = 80


def _neighbours(dim, cutoff_over_l0, skin_over_l0, multiplier):
    r = cutoff_over_l0 + skin_over_l0
    ball = math.pi * r * r if dim == 2 else 4.0 / 3.0 * math.pi * r**3
    return max(1, int(multiplier * ball))


def estimate_bytes(num_particles: int, config, itemsize: int = 8) -> int:
    """Approximate peak bytes of one step of ``num_particles`` particles under ``config``."""
    k = _neighbours(config.dim, config.cutoff / config.l0, config.skin, config.capacity_multiplier)
    per_pair = PAIR_ARRAYS * itemsize + 4  # + the int32 index
    return int(num_particles * (k * per_pair + PARTICLE_ARRAYS * config.dim * itemsize))


def available_bytes() -> int | None:
    """Memory available to this process (``MemAvailable`` on Linux), or None if unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(num_particles: int, config, itemsize: int = 8, what: str = "this run"):
    """Raise ``ValueError`` if ``what`` would need more memory than is available."""
    need = estimate_bytes(num_particles, config, itemsize)
    have = available_bytes()
    if have is not None and need > have:
        raise ValueError(
            f"{what} needs about {need / 2**30:.1f} GiB ({num_particles:,} particles at "
            f"l0 = {config.l0:g}), more than the {have / 2**30:.1f} GiB available; lower the "
            "resolution (or enlarge the spacing)"
        )
    return need
