"""A package's public names, imported when first used (PEP 562's module ``__getattr__``).

jaxbody's sub-packages re-export their modules' public names; importing them
all up front would load JAX (and, through the data stage, trimesh and Anny)
for a command that only prints its help. :func:`exports` gives a package the
``__getattr__`` and ``__dir__`` that import each name's module on first use.

A few exported functions share their module's name (``measurements.measure``,
``online.reshape``): importing the submodule makes Python set the package's
attribute to the module, which would hide the function. The package's module
type keeps such an attribute unset, so the name goes on meaning the function,
as it did when the package imported everything up front.
"""

from __future__ import annotations

import importlib
import sys
import types

__all__ = ["exports"]


class _Package(types.ModuleType):
    """A package module whose exported names win over its submodules of the same name."""

    def __setattr__(self, name, value):
        exported = self.__dict__.get("_lazy_names", ())
        if name in exported and isinstance(value, types.ModuleType) and value.__name__ == f"{self.__name__}.{name}":
            return  # the submodule stays reachable in sys.modules; the attribute stays the exported function
        super().__setattr__(name, value)


def exports(package: str, names: dict[str, str]):
    """``(__getattr__, __dir__, __all__)`` for ``package``, whose public ``names`` map to the module (absolute,
    or relative to the package with a leading dot) defining each."""
    module = sys.modules[package]
    module.__dict__["_lazy_names"] = frozenset(names)
    module.__class__ = _Package

    def getattr_(name: str):
        if name not in names:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(names[name], package), name)
        module.__dict__[name] = value  # looked up once
        return value

    def dir_():
        return sorted(names)

    return getattr_, dir_, sorted(names)
