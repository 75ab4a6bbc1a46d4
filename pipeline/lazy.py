"""A module imported on its first attribute access.

The sweep's shard processes start once per shard, and pandas alone takes about
0.3 s to import there while a shard needs none of it; modules that use pandas
only inside functions name it through :class:`LazyModule`, so the import
happens where the first function needs it.
"""

from __future__ import annotations

import importlib
from types import ModuleType


class LazyModule:
    """Stands for module ``name``: any attribute access imports it (once; Python caches it)."""

    def __init__(self, name: str):
        self._name = name
        self._module: ModuleType | None = None

    def __getattr__(self, attr: str):
        module = self.__dict__["_module"]
        if module is None:
            module = importlib.import_module(self.__dict__["_name"])
            self.__dict__["_module"] = module
        return getattr(module, attr)

    def __repr__(self) -> str:
        return f"<lazy module {self._name!r}>"
