"""The chain's physics: its parameters (``params``, light) and the engine (``engine``: scipy and the
compiled kernels, ~0.3 s to import). The engine's names are imported when first asked for (PEP 562),
so that a command that needs only the parameters or their errors (``oddchain --help``, a usage error,
``oddchain kick``) does not pay for it."""
from .params import ChainParams, ParameterError, MATERIALS, material

__all__ = ["ChainParams", "ParameterError", "MATERIALS", "material", "ChainEngine", "SimulationDiverged",
           "SingularDynamics"]

_ENGINE_NAMES = ("ChainEngine", "SimulationDiverged", "SingularDynamics")


def __getattr__(name: str):
    if name in _ENGINE_NAMES:
        from . import engine
        return getattr(engine, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
