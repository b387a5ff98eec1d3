"""helicosim.harness: an fmpy-based co-simulation master for FMI 2.0 co-simulation FMUs.

Public API: :func:`run`, :func:`check_system`, :class:`RunResult`, :class:`Simulation`; the CLI is
``helicosim`` (``python -m helicosim``). The harness speaks only FMI: it reads the FMUs'
model descriptions and calls their binaries, never the models' code, so any FMU that fits
the system file's contract runs where ours do. (:mod:`helicosim.build`, beside it, is
the part that makes FMUs from the models' code.)
"""

from .api import DEFAULT_SYSTEM, RunResult, check_system, run
from .errors import ContractError, HelicosimError, ScenarioError, SimulationError, SystemFileError
from .simulation import Simulation

__all__ = [
    "run",
    "check_system",
    "RunResult",
    "Simulation",
    "DEFAULT_SYSTEM",
    "HelicosimError",
    "ContractError",
    "ScenarioError",
    "SimulationError",
    "SystemFileError",
]
