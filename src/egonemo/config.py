"""Typed configs: frozen dataclasses, loaded from YAML and ``--set key=value`` overrides.

Each command's settings are a frozen dataclass with a docstring under every field (the
nerfstudio habit); nested dataclasses group them by concern. This module turns such a class
into a resolved instance: defaults, then a YAML file, then dotted command-line overrides, with
strict checking (an unknown key or a value of the wrong type is an error that names the full
dotted key). Conversion of plain data into dataclasses is done by ``dacite``; what is written
here is only the layering, the dotted overrides, the error messages and the documented YAML dump.
"""

from __future__ import annotations

import ast
import dataclasses
import enum
import hashlib
import inspect
import math
import os
import stat
import tempfile
import textwrap
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import dacite
import yaml

from egonemo.errors import EgonemoError

T = TypeVar("T")


class ConfigError(EgonemoError, ValueError):
    """A config file or override that does not fit its dataclass; the message names the key."""


# --------------------------------------------------------------------------- loading


PACKAGED_CONFIGS = "resources/configs"
"""Where the configs that ship with the package live (the repository's ``configs/``)."""


def packaged_configs() -> list[str]:
    """The names of the configs that ship with the package (``egonemo train --config NAME``)."""
    from importlib import resources

    folder = resources.files("egonemo") / PACKAGED_CONFIGS
    return sorted(
        p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml")
    )


def config_path(path: str | os.PathLike[str]) -> Path:
    """A config file: ``path`` itself when it exists, else, for a bare name (``pretrained`` or
    ``pretrained.yaml``), the config of that name that ships with the package; raises
    :class:`ConfigError` for a name that is neither."""
    source = Path(path)
    if source.exists() or len(source.parts) != 1:
        return source
    from importlib import resources

    name = source.name if source.suffix in (".yaml", ".yml") else f"{source.name}.yaml"
    packaged = Path(str(resources.files("egonemo") / PACKAGED_CONFIGS / name))
    if packaged.is_file():
        return packaged
    raise ConfigError(
        f"config {source}: no such file, nor a packaged config of that name (packaged: "
        f"{', '.join(packaged_configs())})"
    )


def load_config(
    cls: type[T],
    path: str | os.PathLike[str] | None = None,
    overrides: Sequence[str] = (),
    base: T | None = None,
) -> T:
    """Resolve ``cls`` from its defaults, an optional YAML file and ``key=value`` overrides.

    ``base`` replaces the class defaults as the first layer (e.g. a preset).

    Overrides use dotted keys for nested configs (``optim.lr=3e-4``); values are parsed as YAML
    scalars or flow collections (``3``, ``1e-3``, ``true``, ``null``, ``[1, 2]``).
    """
    data = config_to_dict(cls() if base is None else base)
    if path is not None:
        source = config_path(path)
        try:
            loaded = yaml.safe_load(source.read_text())
        except OSError as err:
            raise ConfigError(f"cannot read config file {source}: {err.strerror}") from err
        except yaml.YAMLError as err:
            raise ConfigError(f"config file {source} is not valid YAML: {err}") from err
        if loaded is not None:
            if not isinstance(loaded, Mapping):
                raise ConfigError(f"config file {source}: expected a mapping at top level")
            _check_keys(cls, loaded, prefix="", source=str(source))
            data = _deep_merge(data, loaded)
    for item in overrides:
        key, value = _parse_override(item)
        _check_keys(cls, _nest(key, value), prefix="", source=f"--set {item}")
        data = _deep_merge(data, _nest(key, value))
    return config_from_dict(cls, data)


def config_from_dict(cls: type[T], data: Mapping[str, Any], source: str = "config") -> T:
    """Build ``cls`` from plain data, checking keys and types strictly."""
    _check_keys(cls, data, prefix="", source=source)
    try:
        return dacite.from_dict(cls, dict(data), config=_DACITE_CONFIG)
    except dacite.WrongTypeError as err:
        expected = _type_name(err.field_type)
        value = err.value.value if isinstance(err.value, _Rejected) else err.value
        raise ConfigError(
            f"{source}: field '{err.field_path}' expects {expected}, "
            f"got {value!r} ({type(value).__name__})"
        ) from err
    except dacite.MissingValueError as err:
        raise ConfigError(f"{source}: field '{err.field_path}' is required") from err
    except (dacite.DaciteError, ValueError, TypeError) as err:
        raise ConfigError(f"{source}: {err}") from err


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """Plain YAML-ready data (tuples become lists, paths and enums become strings)."""
    if not dataclasses.is_dataclass(cfg) or isinstance(cfg, type):
        raise TypeError(f"expected a dataclass instance, got {type(cfg).__name__}")
    return {f.name: _plain(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}


def config_to_yaml(cfg: Any, comments: bool = False) -> str:
    """YAML text of a config; with ``comments`` each field's docstring precedes it."""
    if not comments:
        return yaml.safe_dump(config_to_dict(cfg), sort_keys=False)
    return "\n".join(_commented_lines(cfg, indent=0)) + "\n"


def save_config(cfg: Any, path: str | os.PathLike[str]) -> None:
    """Write a config as commented YAML, atomically (a reader never sees half a file)."""
    atomic_write_text(Path(path), config_to_yaml(cfg, comments=True))


def config_hash(cfg: Any) -> str:
    """Short stable hash of a config's values (for caches and checkpoints); a plain dict of
    such values (:func:`config_to_dict`) hashes the same as its config."""
    data = cfg if isinstance(cfg, dict) else config_to_dict(cfg)
    text = yaml.safe_dump(data, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def field_docs(cls: type) -> dict[str, str]:
    """The docstring written under each field of a dataclass (empty when there is none)."""
    if cls not in _FIELD_DOCS:
        _FIELD_DOCS[cls] = _parse_field_docs(cls)
    return _FIELD_DOCS[cls]


_FIELD_DOCS: dict[type, dict[str, str]] = {}


def _parse_field_docs(cls: type) -> dict[str, str]:
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    class_def = ast.parse(source).body[0]
    assert isinstance(class_def, ast.ClassDef)
    docs: dict[str, str] = {}
    body = class_def.body
    for node, after in zip(body, [*body[1:], None], strict=True):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            doc = ""
            if (
                isinstance(after, ast.Expr)
                and isinstance(after.value, ast.Constant)
                and isinstance(after.value.value, str)
            ):
                doc = inspect.cleandoc(after.value.value)
            docs[node.target.id] = doc
    return docs


def check_number(
    key: str,
    value: float,
    *,
    at_least: float | None = None,
    above: float | None = None,
    at_most: float | None = None,
    below: float | None = None,
) -> None:
    """Raise a :class:`ConfigError` naming ``key`` unless ``value`` is finite and in bounds.

    For a config's ``__post_init__``: ``check_number("optim.lr", -1.0, above=0)`` raises
    "optim.lr=-1.0: expected a finite number > 0".
    """
    is_int = isinstance(value, int) and not isinstance(value, bool)
    ok = (is_int or isinstance(value, float)) and math.isfinite(value)
    ok = ok and (at_least is None or value >= at_least) and (above is None or value > above)
    ok = ok and (at_most is None or value <= at_most) and (below is None or value < below)
    if ok:
        return
    lower = _bound("[", ">=", at_least) or _bound("(", ">", above)
    upper = _bound("]", "<=", at_most) or _bound(")", "<", below)
    if lower and upper:
        bounds = f" in {lower[0]}, {upper[0]}"
    elif lower or upper:
        bounds = f" {(lower or upper)[1]}"  # type: ignore[index]
    else:
        bounds = ""
    kind = "an integer" if is_int else "a finite number"
    raise ConfigError(f"{key}={value!r}: expected {kind}{bounds}")


def differing_keys(a: Mapping[str, Any], b: Mapping[str, Any], prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two nested mappings (a missing key differs),
    e.g. of two configs' :func:`config_to_dict`."""
    keys = []
    for key in [*a, *(k for k in b if k not in a)]:
        va, vb = a.get(key), b.get(key)
        if isinstance(va, Mapping) and isinstance(vb, Mapping):
            keys += differing_keys(va, vb, f"{prefix}{key}.")
        elif va != vb:
            keys.append(f"{prefix}{key}")
    return keys


def lookup_dotted(data: Mapping[str, Any], dotted: str) -> Any:
    """The value at a dotted key (``crowd.max_walkers``) of nested mappings, None if absent."""
    for part in dotted.split("."):
        if not isinstance(data, Mapping):
            return None
        data = data.get(part)  # type: ignore[assignment]
    return data


def check_numbers(
    key: str, values: Sequence[float], *, non_empty: bool = False, **bounds: float
) -> None:
    """:func:`check_number` on every entry of a list field (named ``key[i]``)."""
    if non_empty and not values:
        raise ConfigError(f"{key}=[]: expected at least one entry")
    for i, value in enumerate(values):
        check_number(f"{key}[{i}]", value, **bounds)


def _bound(bracket: str, op: str, value: float | None) -> tuple[str, str] | None:
    """A bound as one end of an interval (``[0``, ``1)``) and as a comparison (``>= 0``)."""
    if value is None:
        return None
    text = str(value) if isinstance(value, int) else f"{value:g}"
    return (bracket + text if bracket in "[(" else text + bracket), f"{op} {text}"


def atomic_write_text(path: Path, text: str) -> None:
    """Write text to ``path`` through a temporary file and a rename in the same folder."""
    atomic_write_bytes(path, text.encode())


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write bytes to ``path`` through a temporary file and a rename in the same folder; a
    file that is replaced keeps its permission bits."""
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        mode = stat.S_IMODE(path.stat().st_mode)
    except FileNotFoundError:
        mode = 0o666 & ~_umask()  # mkstemp makes 0600; give a new file the usual mode
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, mode)
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# --------------------------------------------------------------------------- internals


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class _Rejected:
    """A value a hook refused, carried to the error message unchanged."""

    def __init__(self, value: Any) -> None:
        self.value = value


def _float_hook(value: Any) -> Any:
    # A float field accepts ints and the strings YAML 1.1 leaves unparsed ("3e-4"); not bools.
    if isinstance(value, bool):
        return _Rejected(value)
    if isinstance(value, int):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def _int_hook(value: Any) -> Any:
    return _Rejected(value) if isinstance(value, bool) else value


_DACITE_CONFIG = dacite.Config(
    strict=True,
    cast=[tuple, Path, enum.Enum],
    type_hooks={float: _float_hook, int: _int_hook},
)


def _type_name(tp: Any) -> str:
    if isinstance(tp, type):
        return tp.__name__
    return str(tp).replace("typing.", "")


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return config_to_dict(value)
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _nested_dataclass(tp: Any) -> type | None:
    """The dataclass inside a field type (``X`` or ``X | None``), else None."""
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return tp
    args = [a for a in typing.get_args(tp) if a is not type(None)]
    if len(args) == 1 and dataclasses.is_dataclass(args[0]) and isinstance(args[0], type):
        return args[0]
    return None


def _check_keys(cls: type, data: Mapping[str, Any], prefix: str, source: str) -> None:
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if key not in names:
            known = ", ".join(sorted(names))
            raise ConfigError(f"{source}: unknown key '{dotted}' (known keys here: {known})")
        sub = _nested_dataclass(hints[key])
        if sub is not None and isinstance(value, Mapping):
            _check_keys(sub, value, prefix=f"{dotted}.", source=source)
        elif sub is not None and value is not None:
            raise ConfigError(f"{source}: '{dotted}' is a section; expected a mapping of its keys")


def _deep_merge(base: Mapping[str, Any], update: Mapping[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in update.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = _deep_merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def _nest(dotted_key: str, value: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    node = out
    parts = dotted_key.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value
    return out


def _parse_override(item: str) -> tuple[str, Any]:
    key, sep, raw = item.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ConfigError(f"--set {item!r}: expected key=value (dotted keys for sections)")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as err:
        raise ConfigError(f"--set {item!r}: cannot parse the value: {err}") from err
    return key, value


def _commented_lines(cfg: Any, indent: int) -> list[str]:
    pad = " " * indent
    docs = field_docs(type(cfg))
    lines: list[str] = []
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        for doc_line in docs.get(f.name, "").splitlines():
            lines.append(f"{pad}# {doc_line}".rstrip())
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            lines.append(f"{pad}{f.name}:")
            lines.extend(_commented_lines(value, indent + 2))
        else:
            dumped = yaml.safe_dump(
                {f.name: _plain(value)}, default_flow_style=True, sort_keys=False, width=10**6
            ).strip()
            # safe_dump wraps a flow mapping in braces; keep the bare `key: value` inside.
            lines.append(f"{pad}{dumped[1:-1] if dumped.startswith('{') else dumped}")
    return lines
