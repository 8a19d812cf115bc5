"""A package's public names loaded on first use (PEP 562), so that importing the package (``hop-monitor
--help``) does not import scipy: ``__getattr__, __dir__, __all__ = lazy_exports(__name__, globals(), PUBLIC)``
with PUBLIC mapping each submodule to the public names it holds."""

from __future__ import annotations

import importlib
from typing import Any, Callable, Mapping, MutableMapping, Sequence

__all__ = ["lazy_exports"]


def lazy_exports(package: str, namespace: MutableMapping[str, Any], public: Mapping[str, Sequence[str]]
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """The package's ``__getattr__`` and ``__dir__``, and its ``__all__``."""
    where = {name: module for module, names in public.items() for name in names}
    names = [name for module_names in public.values() for name in module_names]

    def __getattr__(name: str) -> Any:
        if name in where:
            value = getattr(importlib.import_module(f"{package}.{where[name]}"), name)
            namespace[name] = value
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(names))

    return __getattr__, __dir__, names
