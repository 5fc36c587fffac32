"""Progress bars for long runs (tqdm, in a terminal or a Jupyter notebook)."""

from __future__ import annotations

import os
import sys

__all__ = ["interactive", "progress_bar"]


def interactive() -> bool:
    """Whether a progress bar is wanted by default: stderr is a terminal, or the code runs in a
    Jupyter kernel; never when the ``CI`` environment variable is set or ``MPSAS_PROGRESS=0``
    (``MPSAS_PROGRESS=1`` forces it on)."""
    forced = os.environ.get("MPSAS_PROGRESS")
    if forced is not None:
        return forced not in ("0", "", "false", "False")
    if os.environ.get("CI"):
        return False
    if sys.stderr is not None and sys.stderr.isatty():
        return True
    shell = sys.modules.get("IPython")
    ip = shell.get_ipython() if shell is not None and hasattr(shell, "get_ipython") else None
    return ip is not None and type(ip).__name__ == "ZMQInteractiveShell"


def progress_bar(total, desc):
    """A bar over simulated time up to ``total``: a notebook widget where ipywidgets is
    installed, else a text bar on stderr."""
    kw = dict(
        total=float(total),
        desc=desc,
        dynamic_ncols=True,
        bar_format="{l_bar}{bar}| t = {n:.4g}/{total:.4g} [{elapsed}<{remaining}{postfix}]",
    )
    try:
        from tqdm.auto import tqdm

        return tqdm(**kw)
    except ImportError:  # a Jupyter kernel without ipywidgets ("IProgress not found")
        from tqdm.std import tqdm

        return tqdm(**kw)
