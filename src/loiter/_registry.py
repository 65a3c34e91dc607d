"""The registry every component kind is declared in (guidance laws, observers, targets, sensors,
wind, vehicle), and the scenario field that validates a section through it.

A component declares a *contract* (a frozen dataclass per component kind: its integer ``kind``, its
``name``, its config class, its compiled functions); :class:`Registry` holds the contracts of one
component kind and refuses a kind or a name taken, a config class whose tag is not the name, and any
registration once the engine's dispatch over the kinds was compiled (it would be missed). A
registration from outside the package keys the compiled-kernel disk cache on the registering
module's sources (:func:`loiter._jit.key_on_components`), so that machine code compiled with one
set of components is never loaded with another. :class:`Dispatch` writes the engine's dispatch over
a registry's kinds (one generator for every component kind).

:func:`config_field` is the scenario field of a section (``[guidance]``, ``[observer]``, ...): a
table is validated by the config class registered under its tag (``law = "..."``, ``kind = "..."``),
so a class registered from outside the package is accepted by :class:`loiter.Scenario` like a
built-in one; an unknown tag is refused with the field and the registered names.
"""

from __future__ import annotations

import functools
import textwrap
import typing
from dataclasses import dataclass
from typing import Any, Callable, Generic, TypeVar

from pydantic import BaseModel, ValidationError
from pydantic_core import PydanticCustomError, core_schema

from . import _jit

E = TypeVar("E")


class Registry(Generic[E]):
    """The contracts of one component kind (``what``: e.g. ``"guidance law"``), by integer kind.

    ``tag``: the config field that names the member (``"law"``, ``"kind"``); ``functions``: the
    names of an entry's compiled functions (hashed into the cache key when registered from outside
    the package); ``closed``: the reason the kinds are fixed (a hand-written dispatch that a new
    entry would not reach), in which case only this package's modules may register."""

    def __init__(self, what: str, tag: str | None = None, functions: tuple[str, ...] = (),
                 closed: str | None = None):
        self.what = what
        self.tag = tag
        self.functions = functions
        self.closed = closed
        self._entries: dict[int, E] = {}
        self._frozen: Callable[[], bool] = lambda: False

    def freeze_when(self, test: Callable[[], bool]) -> None:
        """``test()`` true: the dispatch over the registered kinds was compiled (later ones refused)."""
        self._frozen = test

    def add(self, entry: E, module: str | None = None) -> E:
        """Register ``entry`` (a ``ValueError`` for a kind or name taken or a config class that does not
        match; a ``RuntimeError`` after the dispatch was compiled or into a closed registry from
        outside). ``module``: the registering module (default: the entry's config class' module)."""
        kind, name, config = entry.kind, entry.name, getattr(entry, "config", None)
        if not isinstance(kind, int) or isinstance(kind, bool):
            raise ValueError(f"{self.what} {name!r}: kind must be an int, got {kind!r}")
        if not isinstance(name, str) or not name:
            raise ValueError(f"{self.what} kind {kind}: name must be a non-empty string, got {name!r}")
        if kind in self._entries:
            raise ValueError(f"{self.what} kind {kind} is taken by {self._entries[kind].name!r}")
        if any(e.name == name for e in self._entries.values()):
            raise ValueError(f"{self.what} name {name!r} is registered already")
        if config is not None and self.tag is not None:
            tag = _tag_of(config, self.tag)
            if tag != name:
                raise ValueError(f"{self.what} {name!r}: its config class {config.__name__} must have "
                                 f"{self.tag}: Literal[{name!r}] = {name!r} (found {tag!r})")
            if any(getattr(e, "config", None) is config for e in self._entries.values()):
                raise ValueError(f"{self.what} {name!r}: config class {config.__name__} is registered already")
        functions = [getattr(entry, f) for f in self.functions if getattr(entry, f, None) is not None]
        modules = [getattr(getattr(f, "py_func", f), "__module__", "") or "" for f in functions]
        if module is not None:
            modules.append(module)
        if config is not None:
            modules.append(config.__module__)
        external = any(not _is_ours(m) for m in modules)
        if external and self.closed:
            raise RuntimeError(f"{self.what} kinds are fixed ({self.closed}); {name!r} cannot be added "
                               "from outside the package")
        if self._frozen():
            raise RuntimeError(f"{self.what} {name!r} registered after the engine's dispatch was compiled; "
                               "register it when its module is imported, before the first run")
        if external:
            _jit.key_on_components(functions + ([config] if config is not None else []),
                                   identity=f"{self.what}:{name}:{kind}")
        self._entries[kind] = entry
        return entry

    def entries(self) -> tuple[E, ...]:
        """The registered contracts, by kind."""
        return tuple(self._entries[k] for k in sorted(self._entries))

    def get(self, kind) -> E | None:
        return self._entries.get(int(kind))

    def by_name(self, name: str) -> E | None:
        return next((e for e in self._entries.values() if e.name == name), None)

    def configs(self) -> tuple[type[BaseModel], ...]:
        """The registered config classes (each once), by kind."""
        out: list = []
        for e in self.entries():
            c = getattr(e, "config", None)
            if c is not None and c not in out:
                out.append(c)
        return tuple(out)

    def __iter__(self):
        return iter(self.entries())

    def __len__(self) -> int:
        return len(self._entries)


#: numba options of a generated dispatch's compiled body (inlined into its caller: with the kind a
#: constant, as in the kernels compiled for fixed kinds, the branches on it fold away)
DISPATCH_JIT_OPTIONS = {"_nrt": False, "forceinline": True, "error_model": "numpy"}


def literal_kind(kind) -> int | None:
    """The value of a component kind known when a dispatch is compiled: ``kind`` is the numba type
    of the kind argument, an integer literal in the kernels compiled for fixed kinds (they pass their
    kinds as constants down the call chain, :func:`loiter.engine.kernels.kernel_for`), where each
    dispatch then holds the one branch it takes — numba types and lowers only the components the
    kernel runs. ``None`` for a kind known only at run time (the generic kernel), or no type."""
    value = getattr(kind, "literal_value", None)
    return value if isinstance(value, int) and not isinstance(value, bool) else None


class Dispatch:
    """The engine's dispatch over the kinds of ``registry``: the source of

    .. code-block:: python

        def name(kind, ...):          # args
            if kind == k:             # one branch per registered entry
                <body of the entry>
            ...
            return <default>          # an unknown kind

    generated from the entries and compiled in a namespace that holds their functions.
    ``branch(entry, bind, *variant)`` gives an entry's body (source lines; ``None``: no branch, the
    default serves it), calling ``bind(label, fn)`` for each function it calls (the label it may
    use in the source); ``default(*variant)`` the default's expression. ``variant``: what else the
    source depends on (the observers' state width); ``namespace``: constants the bodies use.

    :meth:`compiled_body` is what a numba ``@overload`` returns (generated once per variant and set
    of kinds, and from then on the registry is frozen, :attr:`generated`); :meth:`plain` is the same
    source run as Python, what the dispatcher's plain function calls under ``NUMBA_DISABLE_JIT=1``
    (or from Python), regenerated when the registered kinds change; :meth:`generate` with
    ``functions`` (replacements by id) is a dispatch calling rebound functions (a custom law's
    kernel, :func:`loiter.engine.kernels.rebind`)."""

    def __init__(self, registry: "Registry", name: str, args: str,
                 branch: Callable[..., str | None], default: str | Callable[..., str],
                 namespace: dict | None = None, label: str | None = None,
                 order: Callable[[], tuple[int, ...]] | None = None):
        self.registry = registry
        self.order = order
        self.name = name
        self.args = args
        self.branch = branch
        self.default = default
        self.namespace = dict(namespace or {})
        self.label = label or name
        self.generated = False
        self._compiled = functools.lru_cache(maxsize=None)(self._generate_kinds)
        self._plain = functools.lru_cache(maxsize=None)(self._generate_kinds)

    def source(self, entries, *variant, functions: dict | None = None) -> tuple[str, dict]:
        """The source over ``entries`` and the namespace it is compiled in."""
        functions = functions or {}
        ns = dict(self.namespace)

        def bind(label, fn):
            ns[label] = functions.get(id(fn), fn)
            return label

        lines = [f"def {self.name}({self.args}):"]
        for entry in entries:
            body = self.branch(entry, bind, *variant)
            if body is not None:
                lines.append(f"    if kind == {entry.kind}:\n" + textwrap.indent(body, " " * 8))
        default = self.default(*variant) if callable(self.default) else self.default
        lines.append(f"    return {default}")
        return "\n".join(lines) + "\n", ns

    def generate(self, entries, *variant, functions: dict | None = None):
        """The dispatch over ``entries``, compiled from :meth:`source` (a plain function)."""
        src, ns = self.source(entries, *variant, functions=functions)
        tag = "".join(f"[{v}]" for v in variant)
        exec(compile(src, f"<{self.label}{tag}>", "exec"), ns)
        return ns[self.name]

    def _generate_kinds(self, kinds: tuple[int, ...], *variant):
        return self.generate(tuple(self.registry.get(k) for k in kinds), *variant)

    def compiled_body(self, *variant, kinds: tuple[int, ...] | None = None, kind=None):
        """The body a numba ``@overload`` returns: the dispatch over the registered kinds (or
        ``kinds``); the registry takes no entry afterwards. ``kind``: the numba type of the kind
        argument; a literal (a kernel compiled for fixed kinds passes its kinds so) keeps that one
        kind's branch only (see :func:`literal_kind`)."""
        self.generated = True
        ks = self._kinds() if kinds is None else tuple(kinds)
        lit = literal_kind(kind)
        if lit is not None:
            ks = tuple(k for k in ks if k == lit)
        return self._compiled(ks, *variant)

    def plain(self, *variant, kinds: tuple[int, ...] | None = None):
        """The same dispatch as plain Python, over the kinds registered now (or ``kinds``)."""
        return self._plain(self._kinds() if kinds is None else tuple(kinds), *variant)

    def _kinds(self) -> tuple[int, ...]:
        return self.order() if self.order is not None else tuple(e.kind for e in self.registry.entries())


@dataclass(frozen=True)
class ComponentKind:
    """The contract of a component given by one compiled function (a target's ``state(p, t)``, a
    wind field's ``velocity(p, x, y, t)``, the vehicle's ``turn_rate``): its integer ``kind`` (what
    its config packs), its ``name``, its config class ``config`` (validated fields and
    ``pack(norm) -> ...``; ``None`` where one class packs several kinds by a field) and
    ``function``, the compiled function the engine calls for it."""

    kind: int
    name: str
    config: type | None
    function: Callable


def _is_ours(module: str) -> bool:
    return module == "loiter" or module.startswith("loiter.")


def _tag_of(config: type, tag: str):
    field = getattr(config, "model_fields", {}).get(tag)
    if field is None:
        return None
    args = typing.get_args(field.annotation) if typing.get_origin(field.annotation) is typing.Literal else ()
    return args[0] if len(args) == 1 and field.default == args[0] else None


class RegisteredConfig:
    """Pydantic metadata of a section validated through ``registry`` by its tag (see the module doc)."""

    def __init__(self, registry: Registry):
        self.registry = registry

    def members(self) -> list[type[BaseModel]]:
        """The config classes a table of this section may validate into (the registered ones)."""
        return list(self.registry.configs())

    def validate(self, value: Any):
        configs = self.registry.configs()
        if isinstance(value, configs):
            return value
        tag = self.registry.tag
        if not isinstance(value, dict):
            raise PydanticCustomError("model_type", "Input should be a table (a dict) with a {tag} key",
                                      {"tag": tag})
        names = {_tag_of(c, tag): c for c in configs}
        if tag not in value:
            raise PydanticCustomError("union_tag_not_found", "Unable to extract tag using discriminator {discriminator}",
                                      {"discriminator": repr(tag)})
        config = names.get(value[tag])
        if config is None:
            raise PydanticCustomError(
                "union_tag_invalid",
                "Input tag {tag} found using {discriminator} does not match any of the expected tags: {expected_tags}",
                {"tag": repr(value[tag]), "discriminator": repr(tag),
                 "expected_tags": ", ".join(repr(n) for n in names)})
        try:
            return config.model_validate(value)
        except ValidationError as exc:  # located under the tag, as pydantic's own tagged unions do
            raise ValidationError.from_exception_data(
                exc.title, [{"type": e["type"], "loc": (value[tag], *e["loc"]), "input": e["input"],
                             **({"ctx": e["ctx"]} if "ctx" in e else {})}
                            for e in exc.errors(include_url=False)]) from None

    def __get_pydantic_core_schema__(self, source, handler):
        return core_schema.no_info_plain_validator_function(
            self.validate, serialization=core_schema.plain_serializer_function_ser_schema(
                lambda v, info: v.model_dump(mode=info.mode, by_alias=info.by_alias), info_arg=True))

    def __get_pydantic_json_schema__(self, schema, handler):
        members = self.members()
        return handler(core_schema.tagged_union_schema(
            {_tag_of(c, self.registry.tag): c.__pydantic_core_schema__ for c in members},
            discriminator=self.registry.tag))


def config_field(registry: Registry):
    """The type of a scenario section validated through ``registry`` (see the module doc): to a
    reader and a type checker the union of the config classes registered so far; validated through
    the registry, so that a class registered later is accepted too."""
    return typing.Annotated[typing.Union[registry.configs()], RegisteredConfig(registry)]
