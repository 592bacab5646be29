"""Lazy package exports (PEP 562): a package's public names are imported on first use.

``import torchrl_robust`` (and so ``torchrl_robust.config``, which ``run.py`` validates a
command line with) then costs no torch, TorchRL or tensordict import: a bad value or
``--help`` answers in about a second instead of after several seconds of imports.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(
    namespace: dict[str, Any], exports: dict[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of a package whose names live in its submodules.

    Args:
        namespace: the package's ``globals()``, with its ``__all__`` already assigned; a name,
            once imported, is stored there.
        exports: public name -> the module it is defined in.

    Returns:
        The module-level ``__getattr__`` and ``__dir__`` to assign in the package.

    Examples:
        >>> import torchrl_robust
        >>> torchrl_robust.mix_actions.__module__
        'torchrl_robust.modules.mixing'
        >>> "VertexAdversaryModule" in dir(torchrl_robust)
        True
    """
    package = namespace["__name__"]
    # the package's __all__ (assigned before this call) and its exports are one list: none can drift
    unexported = sorted(set(namespace.get("__all__", ())) - set(exports) - set(namespace))
    if unexported:
        raise ImportError(f"{package}.__all__ names {unexported}, which no lazy export maps to a module")

    def __getattr__(name: str) -> Any:
        module = exports.get(name)
        if module is not None:
            value = getattr(importlib.import_module(module), name)
        elif importlib.util.find_spec(f"{package}.{name}") is not None:
            value = importlib.import_module(f"{package}.{name}")  # a subpackage, as after an eager import
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        namespace[name] = value  # the next lookup is a plain global
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *exports})

    return __getattr__, __dir__
