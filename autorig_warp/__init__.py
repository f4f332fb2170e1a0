"""autorig_warp: fit an animation rig to a human-like mesh.

The method of Ramirez, Susin and Lligadas, "Automatic Adjustment of Rigs to
Extracted Skeletons": voxelize the mesh (§2), thin it to a curve skeleton (§3),
classify skeleton points and match end points to head, hands and feet (§4),
scale the rig in parts and snap the remaining joints onto the skeleton (§5).

The public functions are imported on first use, so ``import autorig_warp`` stays
fast and Warp is only initialised by the stages that launch kernels.
"""

from importlib import import_module

__version__ = "0.1.0"

# public name -> module that defines it
_API = {
    "load_mesh": "autorig_warp.io.mesh",
    "load_rig": "autorig_warp.io.rig",
    "save_rig": "autorig_warp.io.rig",
    "find_roles": "autorig_warp.io.roles",
    "voxelize": "autorig_warp.voxelize",
    "thin": "autorig_warp.thin",
    "skeleton_graph": "autorig_warp.graph",
    "correspond": "autorig_warp.correspond",
    "scale_in_parts": "autorig_warp.fit",
    "adjust_joints": "autorig_warp.fit",
    "fit_rig": "autorig_warp.pipeline",
    "evaluate": "autorig_warp.evaluate",
    "data_path": "autorig_warp.data",
}

__all__ = sorted(_API) + ["types", "InputError", "FitError"]

from .errors import FitError, InputError  # noqa: E402
from . import types  # noqa: E402


def __getattr__(name):
    if name in _API:
        value = getattr(import_module(_API[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'autorig_warp' has no attribute {name!r}")


def __dir__():
    return __all__
