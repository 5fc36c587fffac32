"""Files: states as ``.npz`` (atomic, versioned) and ParaView frames (``.vtu`` + ``.pvd``).

Every ``.npz`` the package writes (``final.npz``, ``last_good.npz``, checkpoints) carries
``format_version``; positions in it are the scene's own coordinates. A file of another version
is refused with the reason, never read with the wrong meaning.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .state import State

__all__ = [
    "FORMAT_VERSION",
    "atomic_savez",
    "check_format",
    "save_state",
    "load_state",
    "write_vtu",
    "write_vtu_series",
]

#: version of the package's ``.npz`` files. 2: positions in the scene's own coordinates (files
#: without a version were written with positions in the neighbour search's shifted box).
FORMAT_VERSION = 2
_STATE_FIELDS = [f.name for f in dataclasses.fields(State)]


def atomic_savez(path, arrays: dict) -> Path:
    """Write ``arrays`` to ``path`` (``.npz``) atomically: a temporary file in the same folder,
    flushed and fsynced, then renamed over ``path`` (a crash mid-write leaves the old file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def check_format(version, path) -> None:
    """Refuse a file whose ``format_version`` is not :data:`FORMAT_VERSION`."""
    if version is None:
        raise ValueError(
            f"{path} has no format_version: it was written by an older mpsas_jax, whose "
            "positions were shifted into the neighbour search's box; rerun to write it anew "
            f"(format {FORMAT_VERSION}: positions in the scene's own coordinates)"
        )
    if int(version) != FORMAT_VERSION:
        raise ValueError(
            f"{path} has format_version {int(version)}; this mpsas_jax reads format "
            f"{FORMAT_VERSION} only"
        )


def save_state(path, state) -> Path:
    """Write every field of a :class:`~mpsas_jax.State` to ``path`` (``.npz``, atomic,
    with ``format_version``)."""
    arrays = {f: np.asarray(getattr(state, f)) for f in _STATE_FIELDS}
    arrays["format_version"] = np.asarray(FORMAT_VERSION)
    return atomic_savez(path, arrays)


def load_state(path) -> State:
    """Read a state written by :func:`save_state` (``final.npz``, ``last_good.npz``)."""
    with np.load(path) as z:
        check_format(z["format_version"] if "format_version" in z.files else None, path)
        return State(**{f: np.asarray(z[f]) for f in _STATE_FIELDS})


def write_vtu(frame, path) -> Path:
    """Write one frame as an unstructured grid of vertex cells.

    Point data: ``velocity`` (3 components), ``density``, ``pressure``, ``energy`` (specific
    internal energy; 0 for liquids), ``kind``. Positions are the scene's own
    coordinates (as every frame holds them); 2D points get ``z = 0``.
    """
    try:
        import meshio
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("VTU output needs meshio: pip install 'mpsas_jax[vtu]'") from e
    pos = np.asarray(frame.position, np.float64)
    n, d = pos.shape
    pts = np.zeros((n, 3))
    pts[:, :d] = pos
    vel = np.zeros((n, 3))
    vel[:, :d] = np.asarray(frame.velocity)
    mesh = meshio.Mesh(
        points=pts,
        cells=[("vertex", np.arange(n).reshape(-1, 1))],
        point_data={
            "velocity": vel,
            "density": np.asarray(frame.density, np.float64),
            "pressure": np.asarray(frame.pressure, np.float64),
            "energy": np.asarray(frame.energy, np.float64),
            "kind": np.asarray(frame.kind, np.int32),
        },
    )
    path = Path(path)
    meshio.write(path, mesh, file_format="vtu")
    return path


def write_vtu_series(frames, folder, *, stem="frame") -> Path:
    """Write every frame as ``folder/stem_NNNN.vtu`` and a ``folder/stem.pvd`` index."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    entries = []
    for k, fr in enumerate(frames):
        name = f"{stem}_{k:04d}.vtu"
        write_vtu(fr, folder / name)
        entries.append(f'    <DataSet timestep="{float(fr.time):.9g}" file={quoteattr(name)}/>')
    pvd = folder / f"{stem}.pvd"
    pvd.write_text(
        '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
        + "\n".join(entries)
        + "\n  </Collection>\n</VTKFile>\n"
    )
    return pvd
