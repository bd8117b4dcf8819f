"""fvcell: FiPy finite volumes for the viscous actin–myosin cell-migration model on an evolving disk."""
from .parameters import Initial, Model, Numerics, Parameters
from .scenes import SCENES, Scene, get_scene

__version__ = "0.1.0"
__all__ = ["Initial", "Model", "Numerics", "Parameters", "SCENES", "Scene", "get_scene", "__version__"]
