"""Open3D, loaded when first used: `from vision.open3d_lazy import o3d` stands where `import open3d as
o3d` would, and the library (about 170 MB resident and 0.8 s to load) comes into the process only when
a job reads a scan or draws a dense part, not in every run.

The standard library's importlib.util.LazyLoader defers the module's execution to its first attribute
access; a process that has loaded open3d already gets that module.
"""

from __future__ import annotations

import importlib.util
import sys
from types import ModuleType


def lazy_module(name: str) -> ModuleType:
    """The module `name`, its import run at the first attribute access (already loaded: as it is)."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.find_spec(name)
    if spec is None or spec.loader is None:
        raise ModuleNotFoundError(f"No module named {name!r}", name=name)
    spec.loader = importlib.util.LazyLoader(spec.loader)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


o3d = lazy_module("open3d")
