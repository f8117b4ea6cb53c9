"""Lazy re-exports (PEP 562): a package's public names, each imported on its first use.

``import posecom`` must stay fast and must not import matplotlib, scipy or trimesh; the names it
re-exports are looked up in their modules only when read.
"""

import sys


def lazy_exports(package, exports):
    """``(__getattr__, __dir__)`` of a package whose public names are imported on first use.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    exports : dict
        Public name -> the module that defines it, relative to ``package`` (``".explore"``);
        ``None`` for a subpackage or submodule of that name.

    Returns
    -------
    __getattr__, __dir__ : callable
        To assign at the package's module level.
    """

    def __getattr__(name):
        import importlib  # here, not at the top: ``import posecom`` does not need it

        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module = exports[name]
        if module is None:
            value = importlib.import_module(f".{name}", package)
        else:
            value = getattr(importlib.import_module(module, package), name)
        setattr(sys.modules[package], name, value)  # later reads skip __getattr__
        return value

    def __dir__():
        return sorted(set(vars(sys.modules[package])) | set(exports))

    return __getattr__, __dir__
