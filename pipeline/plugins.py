"""Plug-ins named in config by their import path: ``package.module.Name``.

A system's analytic model (``system.model``), its simulator (``system.plant``) and its report
builder (``system.report``) are classes or modules the config names; nothing in the pipeline
lists them. A new robot is its own files plus a config: no registry to edit.
"""

from __future__ import annotations

import importlib

from pipeline.errors import ConfigError


def locate(path: str, key: str, kind: type | None = None):
    """The object at import path ``path`` (``pkg.module.Name`` or ``pkg.module:Name``), for
    config key ``key``; a ConfigError naming the key when it does not import, does not exist or
    (with ``kind``) is not a subclass of ``kind``."""
    if not isinstance(path, str) or not path.strip():
        raise ConfigError(f"{key}: '{path}' is not an import path (package.module.Name)")
    module_name, sep, attr = path.partition(":")
    if not sep:
        module_name, _, attr = path.rpartition(".")
    if not module_name or not attr:
        raise ConfigError(f"{key}: '{path}' is not an import path (package.module.Name)")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(f"{key}: cannot import module '{module_name}' of '{path}' ({exc})") from None
    try:
        obj = getattr(module, attr)
    except AttributeError:
        raise ConfigError(f"{key}: module '{module_name}' has no '{attr}' (from '{path}')") from None
    if kind is not None and not (isinstance(obj, type) and issubclass(obj, kind)):
        raise ConfigError(f"{key}: '{path}' is not a {kind.__module__}.{kind.__qualname__} subclass")
    return obj


def locate_module(path: str, key: str):
    """The module at import path ``path``, for config key ``key``."""
    try:
        return importlib.import_module(path)
    except ImportError as exc:
        raise ConfigError(f"{key}: cannot import module '{path}' ({exc})") from None
