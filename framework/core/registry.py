"""Name -> plugin registries, with discovery by entry point or module import.

Every plug-in kind (actions, decision modules, user models, emotion recognisers, question
detectors, ...) is a :class:`Registry` and is found the same way: the built-ins are the
``adaptive-hri`` package's own entry points (``pyproject.toml``), third-party packages declare
entry points in the same groups, and ``--actions MODULE`` (or :func:`load_module`) imports a
module or a ``.py`` file by path whose ``@register_...`` decorators register its plugins. Core
code is never edited to add a plugin.
"""

from __future__ import annotations

import difflib
import functools
import importlib
import importlib.metadata
import importlib.util
import inspect
import sys
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar, Generic, TypeVar, cast

from framework.core.errors import ConfigError

T = TypeVar("T")
C = TypeVar("C")

ACTIONS_GROUP = "adaptive_hri.actions"
DECISION_MODULES_GROUP = "adaptive_hri.decision_modules"
USER_MODELS_GROUP = "adaptive_hri.user_models"


def did_you_mean(word: str, options: Iterable[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest option, or ''."""
    close = difflib.get_close_matches(str(word), list(options), n=1, cutoff=0.6)
    return f"; did you mean '{close[0]}'?" if close else ""


@functools.lru_cache(maxsize=64)
def _group_entry_points(group: str, path: tuple[str, ...]) -> list[importlib.metadata.EntryPoint]:
    """The entry points of ``group`` visible on ``path`` (scanning every installed distribution
    takes milliseconds and registries ask often: once per group and import path)."""
    del path  # the cache key: a changed sys.path is scanned again
    return list(importlib.metadata.entry_points(group=group))


def entry_point_names(group: str) -> list[str]:
    """The plug-in names declared by the entry points of ``group`` (nothing is imported)."""
    return sorted({ep.name for ep in _group_entry_points(group, tuple(sys.path)) if ":" in ep.value})


#: The default of an option a plug-in requires (its constructor has no default for it).
REQUIRED: Any = inspect.Parameter.empty


class Plugin:
    """What every plug-in class has: a ``name`` and its declared options with their defaults.

    ``defaults`` maps every option the plug-in takes to its default (:data:`REQUIRED` if it has
    none). A class that does not declare ``defaults`` itself gets its constructor's keyword
    defaults, recorded once when the class is defined (the scikit-learn estimator API: the
    hyper-parameters are the constructor's). :meth:`Registry.build` merges the user's options
    and the values the framework provides over these defaults; it never looks at the
    constructor.
    """

    name: ClassVar[str] = ""
    defaults: ClassVar[Mapping[str, Any]] = MappingProxyType({})

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "defaults" not in cls.__dict__ and "__init__" in cls.__dict__:
            cls.defaults = MappingProxyType(_keyword_defaults(cls.__init__))


def _keyword_defaults(init: Callable[..., Any]) -> dict[str, Any]:
    params = list(inspect.signature(init).parameters.values())[1:]  # without self
    return {
        p.name: p.default
        for p in params
        if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    }


def _type_problem(default: Any, value: Any) -> str | None:
    """Why ``value`` cannot replace ``default`` (None if it can): the default's JSON-like type."""
    if default is None or default is REQUIRED or value is None:
        return None
    checks: tuple[tuple[type, tuple[type, ...], str], ...] = (
        (bool, (bool,), "true or false"),
        (int, (int,), "an integer"),
        (float, (int, float), "a number"),
        (str, (str,), "a string"),
        (tuple, (list, tuple), "a list"),
        (list, (list, tuple), "a list"),
        (dict, (dict,), "a mapping"),
    )
    for kind, accepted, what in checks:
        if isinstance(default, kind):
            ok = isinstance(value, accepted) and not (kind is not bool and isinstance(value, bool))
            return None if ok else what
    return None


def _origin(item: Any) -> str:
    """Where a plug-in comes from: its module's file (or the module's name)."""
    module = getattr(item, "__module__", None) or "?"
    return str(getattr(sys.modules.get(module), "__file__", None) or module)


class Registry(Generic[T]):
    """A named collection of plugins of one kind (e.g. actions).

    Built-in and third-party plugins are found the same way, through the entry points of the
    registry's group (the built-ins are the ``adaptive-hri`` package's own entry points):

    * ``name = "package.module:Object"`` names one plugin; it is imported only when ``name``
      is first asked for, so listing names or choosing one plugin never imports the others;
    * ``label = "package.module"`` imports a module that registers its plugins itself (with a
      ``@register_...`` decorator); such modules are imported when a name is not found otherwise,
      or when every plugin is listed with :meth:`items`.
    """

    def __init__(self, kind: str, entry_point_group: str | None = None) -> None:
        self.kind = kind
        self.entry_point_group = entry_point_group
        self._items: dict[str, T] = {}
        self._loaded: set[str] = set()  # entry points imported (by "name=value")

    def register(self, name: str, item: T, *, replace: bool = False) -> T:
        if not name or not isinstance(name, str):
            raise ConfigError(f"{self.kind} name must be a non-empty string")
        if name in self._items and self._items[name] is not item and not replace:
            raise ConfigError(
                f"{self.kind} {name!r} of {_origin(item)} is already registered "
                f"by {_origin(self._items[name])}"
            )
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

    def get(self, name: str) -> T:
        """The plugin ``name``; a :class:`ConfigError` naming the available ones if unknown."""
        if name not in self._items:
            self._load(ep for ep in self._entry_points() if ep.name == name and ":" in ep.value)
        if name not in self._items:
            self._load(ep for ep in self._entry_points() if ":" not in ep.value)
        try:
            return self._items[name]
        except KeyError:
            known = self.names()
            raise ConfigError(
                f"unknown {self.kind} {name!r}{did_you_mean(name, known)} "
                f"(available: {', '.join(known) or 'none'})"
            ) from None

    def build(
        self,
        name: str,
        options: Mapping[str, Any] | None = None,
        *,
        provided: Mapping[str, Any] | None = None,
        reserved: Collection[str] = (),
    ) -> Any:
        """Build plug-in ``name``: its :attr:`Plugin.defaults`, then the ``provided`` values the
        framework offers (seed, bus, clock, ...) for the options it declares, then the user's
        ``options``. An option it does not declare, a value of the wrong type or a missing
        required option is a :class:`ConfigError` in one style for every plug-in kind.
        ``reserved`` names provided options the user cannot give (they come with something else,
        e.g. a robot's URL): they are not listed among the options and are refused like unknown ones."""
        factory = cast(Callable[..., Any], self.get(name))
        defaults: Mapping[str, Any] = getattr(factory, "defaults", {})
        options = dict(options or {})
        what = f"{self.kind} {name!r}"
        givable = sorted(k for k in defaults if k not in reserved)
        for key, value in options.items():
            if key not in givable:
                takes = ", ".join(givable) or "none"
                raise ConfigError(
                    f"{what} does not take option {key!r}{did_you_mean(key, givable)} (it takes: {takes})"
                )
            expected = _type_problem(defaults[key], value)
            if expected:
                raise ConfigError(f"{what}: option {key!r} must be {expected} (got {value!r})")
        kwargs = {k: v for k, v in defaults.items() if v is not REQUIRED}
        kwargs.update({k: v for k, v in (provided or {}).items() if k in defaults})
        kwargs.update(options)
        missing = sorted(k for k in defaults if k not in kwargs)
        if missing:
            raise ConfigError(f"{what} needs option(s) {', '.join(missing)}")
        try:
            return factory(**kwargs)
        except ConfigError as exc:
            raise ConfigError(str(exc) if str(exc).startswith(what) else f"{what}: {exc}") from None
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{what}: {exc}") from None

    def find(self, name: str) -> T | None:
        """The plugin ``name`` if there is one (loading its entry point), else None; the fast path
        for lookups on every message (no error, no listing)."""
        item = self._items.get(name)
        if item is None and isinstance(name, str) and self.entry_point_group is not None:
            self._load(ep for ep in self._entry_points() if ep.name == name and ":" in ep.value)
            item = self._items.get(name)
        return item

    def names(self) -> list[str]:
        """Every plugin name. Plugins named by an entry point are not imported; modules that
        register several plugins are (only importing them tells which)."""
        eps = self._entry_points()
        self._load(ep for ep in eps if ":" not in ep.value)
        declared = {ep.name for ep in eps if ":" in ep.value}
        return sorted(set(self._items) | declared)

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in self.names()

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def items(self) -> list[tuple[str, T]]:
        """Every plugin with its object (imports every entry point)."""
        self.discover()
        return sorted(self._items.items())

    def unregister(self, name: str) -> None:
        self._items.pop(name, None)

    def discover(self) -> None:
        """Import every entry point of this registry's group."""
        self._load(self._entry_points())

    def _entry_points(self) -> list[importlib.metadata.EntryPoint]:
        if self.entry_point_group is None:
            return []
        return _group_entry_points(self.entry_point_group, tuple(sys.path))

    def _load(self, entry_points: Iterable[importlib.metadata.EntryPoint]) -> None:
        for ep in entry_points:
            key = f"{ep.name}={ep.value}"
            if key in self._loaded:
                continue
            self._loaded.add(key)
            try:
                obj = ep.load()
            except Exception as exc:  # noqa: BLE001 - report the plugin, not a traceback
                raise ConfigError(
                    f"cannot load {self.kind} plugin {ep.name!r} ({ep.value}): {type(exc).__name__}: {exc}"
                ) from None
            if ":" in ep.value and ep.name not in self._items:
                self.register(ep.name, cast(T, obj))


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
        raise ConfigError(
            f"{exc.filename}:{exc.lineno}:{exc.offset or 1}: syntax error in plugin module: {exc.msg}"
        ) from None
    except Exception as exc:  # noqa: BLE001
        raise ConfigError(f"plugin module {spec!r} failed to import: {type(exc).__name__}: {exc}") from None
