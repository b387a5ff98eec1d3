"""helicosim.build: the helicosim FMUs built with pythonfmu from their facades and the math.

helicosim build [--dest DIR]      # or build_all(dest)
"""

from .builder import build_all, build_fmu, complete_model_description, models

__all__ = ["build_all", "build_fmu", "complete_model_description", "models"]
