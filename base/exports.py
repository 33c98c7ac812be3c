"""A package's public names, imported on first use.

A top-level package lists what other packages import from it (its
``__all__``, docs/design.md) and where each name lives; a name's module is
imported only when the name is first used, so ``import monorec`` or
``import workflows`` costs nothing until a caller needs, say, torch or dask
(``datagen --help`` loads neither).
"""

from __future__ import annotations

import importlib
from typing import Any, Callable, Mapping


def lazy_exports(package: str, exports: Mapping[str, str]) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The module-level ``__getattr__`` and ``__dir__`` of a package whose names load on first use.

    Args:
        package: the package's ``__name__``.
        exports: public name -> the module that defines it; a name equal to
            the last part of its module (``"shard_format": "monorec.shard_format"``)
            exports that module itself.

    Returns:
        ``(__getattr__, __dir__)`` to assign at the package's top level.
    """
    namespace = importlib.import_module(package).__dict__

    def __getattr__(name: str) -> Any:
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module = importlib.import_module(exports[name])
        value = module if exports[name].rpartition(".")[2] == name else getattr(module, name)
        namespace[name] = value  # later lookups skip this function
        return value

    def __dir__() -> list[str]:
        return sorted(exports)

    return __getattr__, __dir__
