"""Loading python configs by `path/to/config.py[:variant]` and applying `key=value` overrides.

As in big_vision: a config file defines `get_config(arg: str) -> ml_collections.ConfigDict`, and
the part after the colon is passed as `arg` (comma-separated variant tokens).
"""
from __future__ import annotations

import ast
import hashlib
import importlib.util
import pathlib
from typing import Iterable

from unimate_jax.errors import ConfigError, UnimateError

__all__ = ["ConfigError", "load_config", "apply_overrides"]


def load_config(spec: str):
    """Returns `get_config(variant)` of the file named by `spec` = "path.py[:variant]"."""
    path, _, variant = spec.partition(":")
    file = pathlib.Path(path)
    if not file.is_file():
        raise ConfigError(f"config file not found: {path}")
    name = "unimate_config_" + hashlib.sha1(str(file.resolve()).encode()).hexdigest()[:10]
    module_spec = importlib.util.spec_from_file_location(name, file)
    module = importlib.util.module_from_spec(module_spec)
    try:
        module_spec.loader.exec_module(module)
    except UnimateError:
        raise
    except Exception as e:  # a broken config file is a user error, reported in one line
        raise ConfigError(f"cannot import config {path}: {type(e).__name__}: {e}") from e
    if not hasattr(module, "get_config"):
        raise ConfigError(f"config {path} defines no get_config(arg)")
    try:
        return module.get_config(variant)
    except UnimateError:
        raise
    except Exception as e:  # user code: a bad variant (configs/curation.py raises ValueError) is
        # a user error, so one line naming the spec, not a traceback from inside the config
        raise ConfigError(f"config {spec}: {type(e).__name__}: {e}") from e


def _parse_value(text: str):
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text  # bare strings: --set data.dir=/tmp/x


def apply_overrides(config, overrides: Iterable[str]):
    """Applies "a.b.c=value" overrides in place; unknown keys raise ConfigError."""
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep:
            raise ConfigError(f"override {item!r} is not of the form key=value")
        *parents, leaf = key.strip().split(".")
        node = config
        for i, part in enumerate(parents):
            if part not in node:
                raise ConfigError(f"unknown config key {'.'.join(parents[:i + 1])!r} in {item!r}")
            node = node[part]
        if leaf not in node:
            known = ", ".join(sorted(node.keys()))
            raise ConfigError(f"unknown config key {key!r}; known keys here: {known}")
        value = _parse_value(raw)
        old = node[leaf]
        if isinstance(old, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(old, tuple) and isinstance(value, list):
            value = tuple(value)
        try:
            node[leaf] = value
        except (TypeError, ValueError) as e:
            raise ConfigError(f"bad value for {key!r}: {e}") from e
    return config
