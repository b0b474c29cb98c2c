from .params import ChainParams, ParameterError, MATERIALS, material
from .engine import ChainEngine, SimulationDiverged, SingularDynamics

__all__ = ["ChainParams", "ParameterError", "MATERIALS", "material", "ChainEngine", "SimulationDiverged",
           "SingularDynamics"]
