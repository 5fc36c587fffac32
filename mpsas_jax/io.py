"""ParaView output: frames as VTK ``.vtu`` files plus a ``.pvd`` time series (via meshio)."""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

__all__ = ["write_vtu", "write_vtu_series"]


def write_vtu(frame, path, *, scene=None) -> Path:
    """Write one frame as an unstructured grid of vertex cells.

    Point data: ``velocity`` (3 components), ``density``, ``pressure``, ``energy`` (specific
    internal energy; 0 for liquids), ``kind``. Positions are
    in the scene's own coordinates when ``scene`` is given; 2D points get ``z = 0``.
    """
    try:
        import meshio
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("VTU output needs meshio: pip install 'mpsas_jax[vtu]'") from e
    pos = np.asarray(frame.position, np.float64)
    if scene is not None:
        pos = scene.physical_position(pos)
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


def write_vtu_series(frames, folder, *, scene=None, stem="frame") -> Path:
    """Write every frame as ``folder/stem_NNNN.vtu`` and a ``folder/stem.pvd`` index."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    entries = []
    for k, fr in enumerate(frames):
        name = f"{stem}_{k:04d}.vtu"
        write_vtu(fr, folder / name, scene=scene)
        entries.append(f'    <DataSet timestep="{float(fr.time):.9g}" file={quoteattr(name)}/>')
    pvd = folder / f"{stem}.pvd"
    pvd.write_text(
        '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
        + "\n".join(entries)
        + "\n  </Collection>\n</VTKFile>\n"
    )
    return pvd
