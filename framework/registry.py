"""Name -> plugin registries, with discovery by entry point or module import.

Actions, decision modules and user models are all found the same way: built-ins register
themselves when their module is imported; third-party packages declare an entry point in one
of the groups below (its target is a module or an object; loading it registers the plugins);
and ``--actions MODULE`` (or ``load_module``) imports a module or a ``.py`` file by path.
Core code is never edited to add a plugin.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Generic, TypeVar, cast

from framework.errors import ConfigError

T = TypeVar("T")
C = TypeVar("C")

ACTIONS_GROUP = "adaptive_hri.actions"
DECISION_MODULES_GROUP = "adaptive_hri.decision_modules"
USER_MODELS_GROUP = "adaptive_hri.user_models"


class Registry(Generic[T]):
    """A named collection of plugins of one kind (e.g. actions)."""

    def __init__(self, kind: str, entry_point_group: str | None = None) -> None:
        self.kind = kind
        self.entry_point_group = entry_point_group
        self._items: dict[str, T] = {}
        self._discovered = False

    def register(self, name: str, item: T, *, replace: bool = False) -> T:
        if not name or not isinstance(name, str):
            raise ConfigError(f"{self.kind} name must be a non-empty string")
        if name in self._items and self._items[name] is not item and not replace:
            raise ConfigError(f"{self.kind} {name!r} is already registered")
        self._items[name] = item
        return item

    def register_class(self, cls: C) -> C:
        """Register a plugin class under its ``name`` attribute (the body of every
        ``@register_...`` decorator); a class without a name is a :class:`ConfigError`."""
        name = getattr(cls, "name", "")
        if not name:
            raise ConfigError(f"{getattr(cls, '__qualname__', cls)!r} needs a non-empty 'name'")
        self.register(name, cast(T, cls))
        return cls

    def decorator(self, name_of: Callable[[T], str]) -> Callable[[T], T]:
        def deco(item: T) -> T:
            self.register(name_of(item), item)
            return item

        return deco

    def get(self, name: str) -> T:
        self.discover()
        try:
            return self._items[name]
        except KeyError:
            known = ", ".join(sorted(self._items)) or "none"
            raise ConfigError(f"unknown {self.kind} {name!r} (known: {known})") from None

    def __contains__(self, name: object) -> bool:
        self.discover()
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        self.discover()
        return iter(sorted(self._items))

    def items(self) -> list[tuple[str, T]]:
        self.discover()
        return sorted(self._items.items())

    def unregister(self, name: str) -> None:
        self._items.pop(name, None)

    def discover(self) -> None:
        """Load every entry point of this registry's group, once."""
        if self._discovered or self.entry_point_group is None:
            return
        self._discovered = True
        for ep in importlib.metadata.entry_points(group=self.entry_point_group):
            try:
                ep.load()
            except Exception as exc:  # noqa: BLE001 - report the plugin, not a traceback
                raise ConfigError(
                    f"cannot load {self.kind} plugin {ep.name!r} ({ep.value}): "
                    f"{type(exc).__name__}: {exc}") from None


_LOADED_FILES: set[str] = set()


def load_module(spec: str) -> None:
    """Import ``spec``: a dotted module name or a path to a ``.py`` file (plugins register)."""
    try:
        if spec.endswith(".py") or "/" in spec or "\\" in spec:
            path = Path(spec)
            if not path.is_file():
                raise ConfigError(f"{spec}: no such Python file")
            resolved = str(path.resolve())
            if resolved in _LOADED_FILES:
                return  # already imported: its plugins are registered
            name = f"hri_plugin_{path.stem}"
            mod_spec = importlib.util.spec_from_file_location(name, path)
            if mod_spec is None or mod_spec.loader is None:
                raise ConfigError(f"{spec}: cannot be imported as a Python module")
            module = importlib.util.module_from_spec(mod_spec)
            sys.modules[name] = module
            mod_spec.loader.exec_module(module)
            _LOADED_FILES.add(resolved)
        else:
            importlib.import_module(spec)
    except ConfigError:
        raise
    except ModuleNotFoundError as exc:
        raise ConfigError(f"cannot import plugin module {spec!r}: {exc}") from None
    except SyntaxError as exc:
        raise ConfigError(f"{exc.filename}:{exc.lineno}:{exc.offset or 1}: syntax error in "
                          f"plugin module: {exc.msg}") from None
    except Exception as exc:  # noqa: BLE001
        raise ConfigError(f"plugin module {spec!r} failed to import: "
                          f"{type(exc).__name__}: {exc}") from None
