"""The CG matrix-vector product with the neighbour slots summed in one reduction and in blocks of
at most 32 (``neighbors.slot_sum``), side by side.

XLA's CPU backend rewrites a reduction over more than 32 elements into a windowed pass of its
own, which first writes every summand to memory; a sum over at most 32 slots fuses with the
gather that produces its summands. This script times ``sum_j c_ij x_j`` both ways on random
neighbour indices (4,184 rows, PySPH's dam-break set-up, and 67,431 rows, the largest dam
break of ``benchmark.py``) at 32 to 97 slots, in a ``fori_loop`` of 100 products, best of 10.

Writes ``slot_sum.json`` and ``slot_sum.png`` next to this file (under a minute)::

    python experiments/slot_sum.py
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from differentiable_benchmark import cpu_name  # noqa: E402  (experiments/ is on sys.path)

from mpsas_jax.neighbors import slot_sum  # noqa: E402

HERE = Path(__file__).resolve().parent
ROWS = (4184, 67431)
SLOTS = (32, 46, 59, 70, 97)
REPEATS = 100


def product_time(rows, slots, rowsum, seed=0):
    """Seconds per product ``x <- x + 1e-3 rowsum(c * x[j])``, best of 10 loops."""
    rng = np.random.default_rng(seed)
    j = jnp.asarray(rng.integers(0, rows, (rows, slots)), jnp.int32)
    c = jnp.asarray(rng.random((rows, slots)))
    x0 = jnp.asarray(rng.random(rows))

    @jax.jit
    def many(c, j, x):
        return jax.lax.fori_loop(0, REPEATS, lambda i, v: v + 1e-3 * rowsum(c * v[j]), x)

    jax.block_until_ready(many(c, j, x0))
    best = np.inf
    for _ in range(10):
        t = time.perf_counter()
        jax.block_until_ready(many(c, j, x0))
        best = min(best, time.perf_counter() - t)
    return best / REPEATS


def main():
    rows_out = []
    for n in ROWS:
        for k in SLOTS:
            plain = product_time(n, k, lambda a: jnp.sum(a, axis=1))
            blocked = product_time(n, k, slot_sum)
            rows_out.append(dict(rows=n, slots=k, plain_s=plain, blocked_s=blocked))
            print(
                f"{n} rows, {k} slots: one reduction {1e6 * plain:.1f} µs, "
                f"blocks of 32 {1e6 * blocked:.1f} µs ({plain / blocked:.2f}x)",
                flush=True,
            )
    data = dict(machine=dict(cpu=cpu_name(), jax=jax.__version__), repeats=REPEATS, rows=rows_out)
    (HERE / "slot_sum.json").write_text(json.dumps(data, indent=2))
    fig, ax = plt.subplots(figsize=(6, 4))
    for n, colour in zip(ROWS, ("C0", "C1")):
        r = [x for x in rows_out if x["rows"] == n]
        ks = [x["slots"] for x in r]
        ax.plot(
            ks,
            [1e9 * x["plain_s"] / (n * x["slots"]) for x in r],
            "o--",
            color=colour,
            label=f"{n:,} rows, one reduction",
        )
        ax.plot(
            ks,
            [1e9 * x["blocked_s"] / (n * x["slots"]) for x in r],
            "o-",
            color=colour,
            label=f"{n:,} rows, blocks of 32",
        )
    ax.set(
        xlabel="neighbour slots K",
        ylabel="ns per pair",
        ylim=(0, None),
        title=f"CG product sum_j c_ij x_j ({cpu_name()[:30]})",
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "slot_sum.png", dpi=110)
    print(f"wrote {HERE / 'slot_sum.json'} and .png")


if __name__ == "__main__":
    main()
