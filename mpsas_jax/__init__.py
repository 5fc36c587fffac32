"""mpsas_jax: a differentiable JAX particle solver for MPS-AS.

MPS-AS (Moving Particle Semi-implicit for All Speeds; Arai & Koshizuka) solves compressible gas
flow and incompressible free-surface flow with one Lagrangian particle algorithm: an explicit
prediction, a matrix-free Helmholtz pressure equation solved by CG, and a correction.
"""

from . import blast as blast
from . import differentiable as differentiable
from . import effects as effects
from . import io as io
from . import multigrid as multigrid
from . import operators as operators
from . import plot as plot
from . import resources as resources
from . import riemann as riemann
from . import scenes as scenes
from . import validation as validation
from .caches import clear_caches as clear_caches
from .config import Config as Config
from .errors import CGConvergenceWarning as CGConvergenceWarning
from .errors import SimulationError as SimulationError
from .kernel import MPSWeight as MPSWeight
from .kernel import WendlandWeight as WendlandWeight
from .kernel import lattice_constants as lattice_constants
from .kernel import weight as weight
from .multigrid import Jacobi as Jacobi
from .multigrid import Multigrid as Multigrid
from .neighbors import Domain as Domain
from .neighbors import NeighborSearch as NeighborSearch
from .neighbors import Pairs as Pairs
from .neighbors import build_pairs as build_pairs
from .pressure import PressureSystem as PressureSystem
from .rollout import make_chunk as make_chunk
from .scenes import Scene as Scene
from .simulate import Frame as Frame
from .simulate import Result as Result
from .simulate import simulate as simulate
from .state import DUMMY as DUMMY
from .state import FLUID as FLUID
from .state import WALL as WALL
from .state import Params as Params
from .state import State as State
from .step import make_step as make_step
from .step import stable_dt as stable_dt
from .sweep import SweepResult as SweepResult
from .sweep import stack_params as stack_params
from .sweep import sweep as sweep

__version__ = "0.1.0"
