"""The time of ``import mpsas_jax`` in a fresh process, with jax-md's neighbour lists loaded
alone (the package's way, ``mpsas_jax.jaxmd``) and after a plain ``import jax_md`` (which
imports every jax-md submodule first, as the package did before).

Each case runs ``repeats`` times in its own fresh Python process; the time is measured inside
the process (``time.perf_counter`` around the imports), so the interpreter's own start is left
out. ``import jax`` alone (with its CPU backend started) is the floor.

Writes ``experiments/import_time.json`` and ``import_time.png``. About a minute on a 2-core
CPU::

    python experiments/import_time.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from blasts import machine  # noqa: E402  (the same record of the machine)

CASES = {
    "import jax (and its CPU backend)": "import jax, jax.numpy as jnp; jnp.zeros(1).block_until_ready()",
    "import mpsas_jax": "import mpsas_jax",
    "import jax_md, then mpsas_jax": "import jax_md; import mpsas_jax",
}


def timed(code: str) -> float:
    """Seconds the statements ``code`` take in a fresh interpreter."""
    prog = f"import time; t = time.perf_counter(); {code}; print(time.perf_counter() - t)"
    out = subprocess.run([sys.executable, "-c", prog], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    results = {}
    for label, code in CASES.items():
        times = [timed(code) for _ in range(args.repeats)]
        results[label] = dict(seconds=times, median=float(np.median(times)))
        print(f"{label}: median {np.median(times):.2f} s ({', '.join(f'{t:.2f}' for t in times)})")
    out = dict(machine=machine(), repeats=args.repeats, cases=results)
    (HERE / "import_time.json").write_text(json.dumps(out, indent=2))
    fig, ax = plt.subplots(figsize=(7, 2.8))
    labels = list(results)
    ax.barh(labels, [results[k]["median"] for k in labels], color=["0.6", "C0", "C3"])
    for k, label in enumerate(labels):
        ax.plot(results[label]["seconds"], [k] * args.repeats, "k.", ms=4)
    ax.set(xlabel="seconds in a fresh process (median; dots: each run)")
    ax.set_title(f"import time ({machine()[:40]})", fontsize=9)
    ax.invert_yaxis()
    fig.tight_layout()
    fig.savefig(HERE / "import_time.png", dpi=120)
    print(f"wrote {HERE / 'import_time.json'} and .png")


if __name__ == "__main__":
    main()
