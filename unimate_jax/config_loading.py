"""Loading python configs by `path/to/config.py[:variant]`, their variant strings, and overrides.

As in big_vision: a config file defines `get_config(arg: str) -> ml_collections.ConfigDict`, and
the part after the colon is passed as `arg`: comma-separated variant tokens, each `name` or
`name=value`. Every config (model/train/data/mesh, curation, evaluation splits) reads its tokens
with the one parser here, `apply_variants(config, arg, handlers)`: a table of
`name -> handler(config, value_or_None)`, applied in order, and an unknown name is one
`ConfigError` listing the valid ones.
"""
from __future__ import annotations

import ast
import hashlib
import importlib.util
import pathlib
from typing import Callable, Iterable, Mapping

from unimate_jax.errors import ConfigError, UnimateError

__all__ = ["ConfigError", "load_config", "apply_overrides", "parse_variants", "apply_variants", "int_arg",
           "float_arg", "set_value", "set_int", "set_float"]

Handler = Callable  # handler(config, value: str | None) -> None; value is None for a plain `name`


def parse_variants(arg: str | None) -> list[tuple[str, str | None]]:
    """"no_topo, frames=180" -> [("no_topo", None), ("frames", "180")]; empty tokens are skipped."""
    out = []
    for raw in (arg or "").split(","):
        token = raw.strip()
        if not token:
            continue
        name, sep, value = token.partition("=")
        out.append((name.strip(), value if sep else None))
    return out


def apply_variants(config, arg: str | None, handlers: Mapping[str, Handler], *, what: str = "config"):
    """Applies a comma-separated variant string to `config` in place (and returns it).

    Args:
      config: the config to edit.
      arg: the variant string ("" leaves the config unchanged).
      handlers: token name -> handler(config, value or None); plain tokens ignore the value.
      what: the word naming the config in the error ("config", "curation", "zoo_heldout").
    Raises:
      ConfigError naming an unknown token and listing the valid ones (before any token is
      applied, so a bad string changes nothing).
    """
    tokens = parse_variants(arg)
    for name, _ in tokens:
        if name not in handlers:
            raise ConfigError(f"unknown {what} variant {name!r}; valid: {', '.join(sorted(handlers))}")
    for name, value in tokens:
        handlers[name](config, value)
    return config


def int_arg(token: str, arg) -> int:
    """The integer after `token=` in a variant string."""
    try:
        return int(arg)
    except (TypeError, ValueError):
        raise ConfigError(f"variant {token}=N needs an integer, got {arg!r}") from None


def float_arg(token: str, arg) -> float:
    """The number after `token=` in a variant string."""
    try:
        return float(arg)
    except (TypeError, ValueError):
        raise ConfigError(f"variant {token}=X needs a number, got {arg!r}") from None


def _node(config, path: str):
    *parents, key = path.split(".")
    for part in parents:
        config = config[part]
    return config, key


def set_value(path: str, value) -> Handler:
    """Handler of a plain token setting the dotted `path` ("model.use_graph_bias") to `value`."""
    def handler(config, arg):
        node, key = _node(config, path)
        node[key] = value
    return handler


def set_int(path: str, token: str | None = None) -> Handler:
    """Handler of `token=N` setting the dotted `path` to N (token defaults to the key's name)."""
    def handler(config, arg):
        node, key = _node(config, path)
        node[key] = int_arg(token or key, arg)
    return handler


def set_float(path: str, token: str | None = None) -> Handler:
    """Handler of `token=X` setting the dotted `path` to the number X."""
    def handler(config, arg):
        node, key = _node(config, path)
        node[key] = float_arg(token or key, arg)
    return handler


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
    except ConfigError as e:  # an unknown variant: one line that also names the spec it came from
        raise ConfigError(f"config {spec}: {e}") from None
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


def model_section(config):
    """The model section of `config`: `config.model` of a full config (model, flow, sampling,
    train, ...), or `config` itself when it is the model section already (the model-level
    checks take either; a converted model's is `model_section(model.config)`)."""
    return config.model if "model" in config else config


def fix_tuples(config) -> None:
    """JSON turns tuples into lists; the configs use tuples (joint buckets, mesh shape, ...)."""
    for key, value in config.items():
        if hasattr(value, "items"):
            fix_tuples(value)
        elif isinstance(value, list):
            config[key] = tuple(tuple(v) if isinstance(v, list) else v for v in value)
