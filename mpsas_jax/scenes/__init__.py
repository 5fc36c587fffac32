"""Ready-made scenes. ``available()`` lists their names; ``get(name, **kwargs)`` builds one."""

from __future__ import annotations

from .base import Scene as Scene
from .base import make_state as make_state
from .base import strip_lattice as strip_lattice
from .blast import noh as noh
from .blast import sedov as sedov
from .gas import MPS_GAS as MPS_GAS
from .gas import shock_tube as shock_tube
from .gas import shock_tube_for as shock_tube_for
from .liquid import DAMPING as DAMPING
from .liquid import PLAIN_LIQUID as PLAIN_LIQUID
from .liquid import DamBreakReference as DamBreakReference
from .liquid import dam_break as dam_break
from .tank import HydrostaticReference as HydrostaticReference
from .tank import hydrostatic as hydrostatic
from .tank import preload as preload

_BUILDERS = {
    "shock_tube": shock_tube,
    "dam_break": dam_break,
    "hydrostatic": hydrostatic,
    "sedov": sedov,
    "noh": noh,
}


def available() -> list[str]:
    """Names of the built-in scenes."""
    return sorted(_BUILDERS)


def describe(name: str) -> str:
    """First line of the builder's docstring for scene ``name``."""
    if name not in _BUILDERS:
        raise ValueError(f"unknown scene {name!r}; valid scenes are {available()}")
    return (_BUILDERS[name].__doc__ or "").strip().splitlines()[0]


def get(name: str, **kwargs) -> Scene:
    """Build scene ``name`` with builder keyword arguments ``kwargs``."""
    if name not in _BUILDERS:
        raise ValueError(f"unknown scene {name!r}; valid scenes are {available()}")
    return _BUILDERS[name](**kwargs)
