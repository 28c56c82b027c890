"""A package's exports imported when first used (PEP 562), not when the package is.

Python runs a package's ``__init__`` before any of its submodules. A package whose
``__init__`` imported its heavy submodules (OpenCV, osmium, shapely, pyproj) would make
every light submodule cost them too, and ``mapval --help`` reads light constants
(argument choices, defaults) from several packages. So a package names each export
and the submodule that defines it; the first ``package.name`` (or ``from package
import name``) imports that submodule. Type checkers see the same names through the
package's ``TYPE_CHECKING`` imports.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping


def exports(package: str, where: Mapping[str, str]) -> Callable[[str], object]:
    """The module ``__getattr__`` of ``package``: ``where`` maps an export to its submodule (``".tile"``)."""

    def __getattr__(name: str) -> object:
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module, package), name)
        setattr(sys.modules[package], name, value)
        return value

    return __getattr__
