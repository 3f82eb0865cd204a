"""The model's replaceable parts, named in the configuration.

Three keys name a part (:data:`pursuit.config.PLUGINS`): ``coding.basis_rule`` (a
function, the basis step of the sparse coders), ``actor_critic.reward`` (a function of
the scales' errors) and ``actor_critic.policy`` (a class, :class:`model.policies.Policy`).
Each has one registry, beside what it registers (:data:`model.sparse.BASIS_RULES`,
:data:`model.agent.REWARDS`, :data:`model.policies.POLICIES`); a value is a key of it,
``"package.module:name"`` (importable where the run runs) or
``"path/to/file.py:name"`` (a file, relative to the working directory).
A part must be deterministic given its inputs and generators for runs to resume bit
for bit. The compiled engine has kernels for the built-in parts only; with another,
that stage runs as written and the run says so once (docs/extending.md).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from pathlib import Path
from typing import Callable

from ..config import ConfigError


def resolve(spec: str, table: dict[str, Callable], key: str) -> Callable:
    """The function ``spec`` names (a key of ``table`` or ``module:function``); a
    :class:`ConfigError` naming ``key`` if there is none."""
    if spec in table:
        return table[spec]
    module, sep, name = spec.rpartition(":")
    if not sep:
        raise ConfigError(f"{key} = {spec!r} is neither {', '.join(map(repr, table))} nor 'module:name'")
    try:
        fn = getattr(_module(module), name)
    except (ImportError, AttributeError, OSError, SyntaxError) as exc:
        raise ConfigError(f"{key} = {spec!r}: cannot import it ({type(exc).__name__}: {exc})") from None
    if not callable(fn):
        raise ConfigError(f"{key} = {spec!r} is neither a function nor a class")
    return fn


def _module(module: str):
    """An importable module, or a ``.py`` file loaded as one (once per process)."""
    if not module.endswith(".py"):
        return importlib.import_module(module)
    path = Path(module).resolve()
    name = "pursuit_rules_" + hashlib.sha1(str(path).encode()).hexdigest()[:12]
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:
            raise ImportError(f"{path} is not a Python file")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        sys.modules[name] = mod
    return sys.modules[name]
