"""The vocabulary of declared settings (pydantic v2): value types, `Table` (a TOML table that
refuses unknown keys, naming the nearest valid one), and pydantic's errors as our one line
``field: got X; expected Y`` (`config_error`). The scenario schema, the controllers' options
and the sweep spec are all declared with it.

**Integers** accept an integral float everywhere (``Np = 5.0`` is 5, ``fuzzy_iterations = 2.0``
is 2, ``seed = 3.0`` is 3); ``5.5``, ``true`` and ``"5"`` are refused. JSON Schema's own
``integer`` type means the same (a number with a zero fractional part), so both agree; and a
sweep that draws or grids a field with floats stays valid. **Numbers** accept integers and
floats, never booleans or strings, never NaN or inf. **Booleans** are only ``true``/``false``.

**Why pydantic** (and not msgspec or attrs + cattrs): its errors come as data -- a location
tuple, an error type, the input and the constraint (``{'type': 'greater_than', 'loc':
('obstacles', 1, 'radius'), 'input': -1, 'ctx': {'gt': 0}}``) -- so each turns into our one line
``field: got X; expected Y`` without parsing English, and a validator can raise an error type of
its own (``unknown_key``, with the valid keys) that arrives unchanged. msgspec 0.23's
``ValidationError`` is one English string without the input (``Expected `int` >= 1 - at
`$.controller.Np```, ``Object contains unknown field `Npp` - at `$.controller```): the field
path would have to be parsed out of the text and the value looked up again, and the "did you
mean" list rebuilt from our own copy of the keys. attrs + cattrs has no JSON Schema. Speed does
not decide it: validating ``workcell`` takes 0.03 ms, and building these models 0.10 s once per
process (measured here, 2-core x86_64, pydantic 2.14), next to a parse that then compiles MuJoCo
models and a run of a second or more.
"""

from __future__ import annotations

import difflib
import math
import re
import types
from typing import Annotated, Any, NoReturn, TypeVar, Union, get_args, get_origin

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    model_validator,
)
from pydantic.json_schema import GenerateJsonSchema
from pydantic.types import AllowInfNan, Strict
from pydantic_core import PydanticCustomError

from mjnmpc.errors import ConfigError, unknown_key

__all__ = [
    "Bool",
    "F",
    "FileName",
    "FrozenDict",
    "FrozenList",
    "INTEGRAL",
    "Int",
    "Integer",
    "Label",
    "MAX_NAME",
    "MAX_PATH_TEXT",
    "MAX_TEXT",
    "NAME_EXPECTED",
    "Name",
    "NonNegative",
    "Number",
    "Positive",
    "Str",
    "Table",
    "Text",
    "config_error",
    "fail",
    "freeze",
    "json_schema",
    "thaw",
    "validate",
]

MAX_NAME = 100  # characters of a name (it becomes a directory name: runs/NAME-KIND)
MAX_TEXT = 2000  # characters of a description
MAX_PATH_TEXT = 4096  # characters of a file path (Linux's PATH_MAX)


# -- value types --------------------------------------------------------------------------------
def _integral(v: object) -> object:
    """An integral float (5.0) is the integer 5; everything else is left for the strict check."""
    if isinstance(v, float) and math.isfinite(v) and v.is_integer():
        return int(v)
    return v


# An integer with bounds is ``Annotated[Int, Field(ge=.., le=..), INTEGRAL]``: the bounds sit
# inside the conversion of integral floats, so that they are the JSON Schema's
# ``minimum``/``maximum`` too (after it, pydantic would name them ``ge``/``le``).
Int = Annotated[int, Strict()]
INTEGRAL = BeforeValidator(_integral)
Integer = Annotated[Int, INTEGRAL]  # any integer (5.0 is 5)
Number = Annotated[float, Strict(), AllowInfNan(False)]  # an int or a float, finite; no bool
Bool = Annotated[bool, Strict()]
Str = Annotated[str, Strict()]
Positive = Annotated[Number, Field(gt=0)]
NonNegative = Annotated[Number, Field(ge=0)]
# Text without NUL (no file name or terminal takes one): a description
Text = Annotated[Str, Field(max_length=MAX_TEXT, pattern=r"^[^\x00]*$")]
# A short non-empty string without NUL: a site name, a controller kind
Label = Annotated[Str, Field(min_length=1, max_length=MAX_NAME, pattern=r"^[^\x00]+$")]
# A file path: non-empty, no NUL, at most PATH_MAX
FileName = Annotated[Str, Field(min_length=1, max_length=MAX_PATH_TEXT, pattern=r"^[^\x00]+$")]
# A name: printable, no path separator, not starting with a dot (it names runs/NAME-KIND, which
# must stay inside runs/: '../../x' or '/abs' would escape it)
Name = Annotated[
    Str,
    Field(min_length=1, max_length=MAX_NAME, pattern=r"^[^\x00-\x1f\x7f/\\.][^\x00-\x1f\x7f/\\]*$"),
]
NAME_EXPECTED = (
    f"a string of 1 to {MAX_NAME} printable characters, no '/' or '\\', not starting with '.'"
)


def F(default: Any = ..., expected: str = "", **kw: Any) -> Any:
    """A field whose ``expected`` phrase is both the JSON Schema's description (an editor shows
    it) and the "expected ..." of its error line."""
    return Field(default, description=expected, **kw)


class Table(BaseModel):
    """A TOML table: unknown keys are refused, naming the nearest valid one; read-only once
    validated."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if isinstance(data, dict):
            valid = cls.model_fields
            for key in data:
                if key not in valid:
                    raise PydanticCustomError(
                        "unknown_key", "unknown key {key}", {"key": key, "valid": sorted(valid)}
                    )
        return data


def fail(field: str | None, value: Any, expected: str) -> PydanticCustomError:
    """A validator's own error: ``field`` (relative to the table, or None for the table)."""
    ctx = {"expected": expected, "value": value}
    if field:
        ctx["field"] = field
    return PydanticCustomError("config", "{expected}", ctx)


# -- errors as one line ---------------------------------------------------------------------------
_FALLBACK = {
    "model_type": "a table",
    "dict_type": "a table",
    "model_attributes_type": "a table",
    "list_type": "a list",
    "tuple_type": "a list",
    "float_type": "a number",
    "int_type": "an integer",
    "bool_type": "true or false",
    "string_type": "a string",
    "finite_number": "a finite number",
}


def _unwrap(ann):
    """(type, description, discriminated) of a possibly Annotated type."""
    desc, disc = None, False
    while get_origin(ann) is Annotated:
        args = get_args(ann)
        for m in args[1:]:
            if isinstance(m, Discriminator):
                disc = True
            d = getattr(m, "description", None)
            if isinstance(d, str) and d:
                desc = d
        ann = args[0]
    return ann, desc, disc


def _tag_of(ann) -> str | None:
    for m in get_args(ann)[1:] if get_origin(ann) is Annotated else ():
        if isinstance(m, Tag):
            return m.tag
    return None


def _walk(model: Any, loc: tuple) -> tuple[list[str | int], tuple[int, str | None], Any]:
    """Follow ``loc`` through the schema: ``(shown, (n, description), node)`` -- the loc's parts
    without union tags, the deepest node on the way with a description (the first n parts
    reach it), and the type where the walk stopped."""
    ann: Any = model
    shown: list[str | int] = []
    best: tuple[int, str | None] = (0, None)
    i, field_disc = 0, False
    while True:
        ann, desc, disc = _unwrap(ann)
        disc, field_disc = disc or field_disc, False
        if desc:
            best = (len(shown), desc)
        if i >= len(loc):
            break
        part, origin = loc[i], get_origin(ann)
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            f = ann.model_fields.get(part) if isinstance(part, str) else None
            if f is None:
                break
            shown.append(part)
            i += 1
            if f.description:
                best = (len(shown), f.description)
            field_disc = f.discriminator is not None or any(
                isinstance(m, Discriminator) for m in f.metadata
            )
            ann = f.annotation
            continue
        if origin in (Union, types.UnionType):
            members = [a for a in get_args(ann) if a is not type(None)]
            if disc:
                match = [a for a in members if _tag_of(a) == part]
                if not match:
                    break
                ann, i = match[0], i + 1
                continue
            if len(members) == 1:
                ann = members[0]
                continue
            break
        if origin in (list, tuple) and isinstance(part, int):
            shown.append(part)
            i += 1
            ann = get_args(ann)[0]
            continue
        if origin is dict and isinstance(part, str):
            shown.append(part)
            i += 1
            ann = get_args(ann)[1]
            continue
        break
    return shown, best, ann


def _dotted(parts) -> str:
    """('obstacles', 1, 'radius') -> 'obstacles[1].radius'; a key with a dot is quoted as in
    TOML (random."obstacles.0.radius")."""
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            key = f'"{p}"' if "." in str(p) or not str(p) else str(p)
            out += ("." if out else "") + key
    return out


def _lookup(data, parts):
    node = data
    for p in parts:
        try:
            node = node[p]
        except (KeyError, IndexError, TypeError):
            return None
    return node


def _relative(field: str) -> list:
    """'settings[2].label' -> ['settings', 2, 'label']."""
    out = []
    for name, idx in re.findall(r"([^.\[\]]+)|\[(\d+)\]", field):
        out.append(int(idx) if idx else name)
    return out


def config_error(
    exc: ValidationError, model: Any, data: Any, root: str, *, nested: bool = False
) -> ConfigError:
    """The first of pydantic's errors as our one line: field path, got, expected, did you mean.
    ``root`` names the whole input; with ``nested`` it also prefixes every field path (a
    ``[controller]`` table validated on its own: ``controller.Np``)."""
    err = exc.errors(include_url=False)[0]
    kind, loc, ctx = err["type"], tuple(err["loc"]), err.get("ctx") or {}
    shown, (n, desc), node = _walk(model, loc)

    def where(parts: list) -> str:
        dotted = _dotted(parts)
        return f"{root}.{dotted}" if nested and dotted else dotted or root

    if kind == "unknown_key":
        return unknown_key(where(shown), str(ctx["key"]), ctx["valid"])
    if kind == "extra_forbidden" and isinstance(node, type) and issubclass(node, BaseModel):
        return unknown_key(where(shown), str(loc[-1]), node.model_fields)  # a plain model's
    if kind == "config":  # our validators' own errors
        parts = shown + _relative(ctx.get("field", ""))
        value = ctx["value"] if "value" in ctx else _lookup(data, parts)
        return ConfigError(where(parts), value, ctx["expected"])
    parts = shown[:n] if desc else shown
    expected = desc or _FALLBACK.get(kind) or err["msg"][0].lower() + err["msg"][1:]
    if kind == "finite_number":
        expected = (
            expected.replace("a number", "a finite number", 1)
            if "a number" in expected
            else "a finite number"
        )
    if kind == "missing":
        expected += " (required)"
    if kind == "literal_error" and isinstance(err["input"], str):
        close = difflib.get_close_matches(
            err["input"], re.findall(r"'([^']*)'", ctx["expected"]), n=1
        )
        if close:
            expected += f"; did you mean {close[0]!r}?"
    return ConfigError(where(parts), _lookup(data, parts), expected)


M = TypeVar("M", bound=BaseModel)


def validate(model: type[M], data: Any, root: str, *, nested: bool = False) -> M:
    """``data`` validated by ``model``, or `ConfigError` (one line; see `config_error`)."""
    if not isinstance(data, dict):
        raise ConfigError(root, type(data).__name__, "a TOML table")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise config_error(exc, model, data, root, nested=nested) from None


# -- JSON Schema ----------------------------------------------------------------------------------
class _TomlSchema(GenerateJsonSchema):
    """TOML has no null: an optional field is just absent, so ``X | None`` is ``X``."""

    def nullable_schema(self, schema):
        return self.generate_inner(schema["schema"])

    def field_title_should_be_set(self, schema) -> bool:
        return False


def _drop_null_defaults(node):
    if isinstance(node, dict):
        if "default" in node and node["default"] is None:
            del node["default"]
        for v in node.values():
            _drop_null_defaults(v)
    elif isinstance(node, list):
        for v in node:
            _drop_null_defaults(v)
    return node


def json_schema(model: type[BaseModel], title: str) -> dict:
    """The JSON Schema of ``model`` as an editor reads a TOML file with it."""
    schema = _drop_null_defaults(model.model_json_schema(schema_generator=_TomlSchema))
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, **schema}


# -- frozen containers ------------------------------------------------------------------------------
_READ_ONLY = (
    "read-only: a scenario is frozen; mjnmpc.override(scenario, {'section.key': value}) makes a "
    "changed copy"
)


def _read_only(*args: Any, **kwargs: Any) -> NoReturn:
    raise TypeError(_READ_ONLY)


class FrozenDict(dict):
    """A read-only ``dict`` (a scenario's ``raw`` and ``controller`` tables): every mutating
    method raises `TypeError`; a copy (`thaw`, ``dict(d)``) is a plain dict. ``options`` is the
    validated model of the table, when it has one (a controller's declared options)."""

    options: BaseModel | None

    def __init__(self, data: Any = (), options: BaseModel | None = None) -> None:
        dict.__init__(self, data)
        object.__setattr__(self, "options", options)

    __setitem__ = __delitem__ = __ior__ = _read_only
    clear = pop = popitem = setdefault = update = _read_only
    __setattr__ = _read_only

    def __reduce__(self) -> tuple:
        return (FrozenDict, (dict(self), self.options))


class FrozenList(list):
    """A read-only ``list`` (the arrays of a frozen table): every mutating method raises
    `TypeError`; it compares equal to a list with the same items."""

    __setitem__ = __delitem__ = __iadd__ = __imul__ = _read_only
    append = extend = insert = pop = remove = clear = sort = reverse = _read_only

    def __reduce__(self) -> tuple:
        return (FrozenList, (list(self),))


def freeze(value: Any) -> Any:
    """A deep read-only copy of a TOML-like value: dicts become `FrozenDict`, lists and tuples
    `FrozenList`; other values are kept (they are immutable)."""
    if isinstance(value, dict):
        return FrozenDict({k: freeze(v) for k, v in value.items()})
    if isinstance(value, (list, tuple)):
        return FrozenList(freeze(v) for v in value)
    return value


def thaw(value: Any) -> Any:
    """A deep mutable copy: dicts (`FrozenDict` too) become plain dicts, lists (and tuples)
    plain lists."""
    if isinstance(value, dict):
        return {k: thaw(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [thaw(v) for v in value]
    return value
