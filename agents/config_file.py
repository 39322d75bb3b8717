"""``train.py --config FILE``: a JSON or YAML file of settings, each value checked as its flag would be.

The file holds ``{field: value, section: {field: value}}`` (``train.Args``' fields; the sections ``ppo``, ``sac`` and
``env`` are :class:`agents.config.PPOConfig`, :class:`agents.config.SACConfig` and
:class:`uav_secure_env.EnvConfig`), or is a run's ``settings.json``. A value must have its field's type as the flag
parses it, checked here against the field's annotation (``true``/``false`` for a switch, an integer, a number, a path
as a string, one of a field's choices, a list of integers, ``null`` where the flag may be unset): ``{"randomize":
"false"}`` is an error, never a switch turned on. The sections' ranges are then checked by their own
``__post_init__``, and the run's checks (``train.parse``) apply to the file's values as to the flags'.

YAML is read with PyYAML's safe loader and YAML 1.2's numbers: ``learning_rate: 1e-4`` is the number 1e-4, not the
string PyYAML's YAML 1.1 makes of it. Every failure is one line naming the file: unreadable, over
:data:`~uav_secure_env.scenario.MAX_FILE_BYTES`, malformed (with YAML's line and column), an unknown key, a value
of the wrong type.
"""

from __future__ import annotations

import dataclasses
import re
import types
import typing
from pathlib import Path
from typing import Any, Literal

from uav_secure_env.scenario import read_text

__all__ = ["read_config_file", "check_value"]

#: YAML 1.2's floats (``1e-4``, ``.5``, ``-2.5E+3``), which YAML 1.1 and so PyYAML read as strings without a dot.
_YAML12_FLOAT = re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$|^[-+]?\.(?:inf|Inf|INF)$"
                           r"|^\.(?:nan|NaN|NAN)$")


def _yaml(text: str, path: str) -> Any:
    try:
        import yaml
    except ImportError:
        raise ValueError(f"--config {path}: a YAML file needs PyYAML (pip install pyyaml); or write it as JSON") \
            from None

    class Loader(yaml.SafeLoader):
        """The safe loader with YAML 1.2's floats."""

    Loader.add_implicit_resolver("tag:yaml.org,2002:float", _YAML12_FLOAT, list("-+0123456789."))
    try:
        return yaml.load(text, Loader=Loader)  # noqa: S506 -- the safe loader's subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise ValueError(f"--config {path}: not valid YAML{where} ({' '.join(str(problem).split())})") from None


def read_config_file(path: str, args_type: type, sections: tuple[str, ...], recorded_only: tuple[str, ...]) -> dict:
    """The settings in a ``--config`` file, as ``{field: value, section: {field: value}}`` of ``args_type``.

    JSON, or YAML by the ``.yaml``/``.yml`` suffix. A run's settings.json (with ``config`` and ``env_config``) is read
    as the run's settings, less the keys that only record it (``recorded_only``). An unknown key or a value of the
    wrong type is an error naming it (see the module docstring)."""
    if not path.strip():
        raise ValueError("--config: must be a path, got an empty string")
    text = read_text(path, "--config", ValueError)
    if Path(path).suffix.lower() in (".yaml", ".yml"):
        data = _yaml(text, path)
    else:
        import json

        try:
            data = json.loads(text)
        except ValueError as exc:
            raise ValueError(f"--config {path}: not valid JSON ({exc})") from None
        except RecursionError:
            raise ValueError(f"--config {path}: not usable JSON (nested too deeply)") from None
    if not isinstance(data, dict):
        raise ValueError(f"--config {path}: expected an object of settings, got {type(data).__name__}")
    if "env_config" in data or isinstance(data.get("config"), dict):  # a run's settings.json
        data = {k: v for k, v in data.items() if k not in recorded_only}
        algo = data.get("algo", "ppo")
        if "config" in data:
            data[algo if algo in ("ppo", "sac") else "ppo"] = data.pop("config")
        if "env_config" in data:
            data["env"] = data.pop("env_config")
    fields = {f.name: f for f in dataclasses.fields(args_type)}
    known = set(fields) - {"config"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"--config {path}: unknown settings {unknown}; valid ones are {sorted(known)}")
    hints = typing.get_type_hints(args_type)
    for name, value in data.items():
        if name in sections:
            if not isinstance(value, dict):
                raise ValueError(f"--config {path}: {name} must be an object of settings, got {type(value).__name__}")
            section = type(fields[name].default)
            names = {f.name for f in dataclasses.fields(section)}
            wrong = sorted(set(value) - names)
            if wrong:
                raise ValueError(f"--config {path}: unknown {name} settings {wrong}; valid ones are {sorted(names)}")
            section_hints = typing.get_type_hints(section)
            for key, item in value.items():
                check_value(f"--config {path}: {name}.{key}", section_hints[key], item)
        else:
            check_value(f"--config {path}: {name}", hints[name], value)
    return data


def check_value(where: str, hint: Any, value: Any) -> None:
    """Raise ValueError (``where``, what the field takes, what it got) unless ``value``, as read from JSON or YAML,
    is of the annotated type ``hint`` as the flag would parse it."""
    if not _fits(hint, value):
        raise ValueError(f"{where} must be {_describe(hint)}, got {value!r}")


def _members(hint: Any) -> tuple:
    return typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else ()


def _fits(hint: Any, value: Any) -> bool:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if _members(hint):
        return any(_fits(member, value) for member in _members(hint))
    if hint is type(None):
        return value is None
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    if origin is Literal:
        return any(type(value) is type(choice) and value == choice for choice in args)
    if origin in (list, tuple):
        item = args[0] if args else Any
        return isinstance(value, list) and all(item is Any or _fits(item, v) for v in value)
    return True  # a type this checker does not know: its own validation decides


def _describe(hint: Any) -> str:
    if _members(hint):
        parts = [_describe(m) for m in _members(hint) if m is not type(None)]
        return " or ".join(parts) + (" or null" if type(None) in _members(hint) else "")
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is Literal:
        return f"one of {list(args)}"
    if origin in (list, tuple):
        return f"a list of {_describe(args[0]).replace('an integer', 'integers').replace('a number', 'numbers')}" \
            if args else "a list"
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(hint, str(hint))
