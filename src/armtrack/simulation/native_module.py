"""The compiled sample period's extension module: whether it is installed, built against this
Pinocchio and not disabled (``ARMTRACK_NO_NATIVE=1``), and why not otherwise (one logged notice).
"""

from __future__ import annotations

import importlib
import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType
from typing import Any

ENV_DISABLE = "ARMTRACK_NO_NATIVE"
MODULE = "_armtrack_native"
#: the module the build writes next to the extension: COMPILED (bool) and REASON (why not)
BUILD_NOTE = "_armtrack_build"

_log = logging.getLogger("armtrack")
_loaded: dict[str, Any] = {}


def disabled_by_env() -> bool:
    """Whether ``ARMTRACK_NO_NATIVE`` asks for the Python path."""
    return os.environ.get(ENV_DISABLE, "") not in ("", "0")


def module() -> ModuleType | None:
    """The extension module, or None (disabled, missing, or built for another Pinocchio)."""
    if disabled_by_env():
        return None
    if "module" not in _loaded:
        _loaded["module"], _loaded["reason"] = _load()
        if _loaded["module"] is None:
            _log.warning("armtrack: %s; the sampled loop runs its Python path", _loaded["reason"])
    return _loaded["module"]


@contextmanager
def disabled() -> Iterator[None]:
    """Within the block, the Python path (as with ``ARMTRACK_NO_NATIVE=1``); for comparisons."""
    old = os.environ.get(ENV_DISABLE)
    os.environ[ENV_DISABLE] = "1"
    try:
        yield
    finally:
        if old is None:
            del os.environ[ENV_DISABLE]
        else:
            os.environ[ENV_DISABLE] = old


def unavailable_reason() -> str | None:
    """Why :func:`module` is None (None when it is available)."""
    if disabled_by_env():
        return f"disabled by {ENV_DISABLE}"
    return None if module() is not None else _loaded["reason"]


def status() -> dict[str, Any]:
    """Which sample-period implementation this installation offers, and why (for
    ``armtrack --version`` and summary.json): ``{"available": "compiled" | "python", "why": a
    sentence, "built": whether the install built the compiled one (None: not recorded)}``.
    Unlike :func:`module` it logs nothing."""
    built, _ = build_note()
    if disabled_by_env():
        return {"available": "python", "why": unavailable_reason(), "built": built}
    if "module" not in _loaded:
        _loaded["module"], _loaded["reason"] = _load()
    mod = _loaded["module"]
    if mod is None:
        return {"available": "python", "why": _loaded["reason"], "built": built}
    version = getattr(mod, "PINOCCHIO_VERSION", "?")
    return {"available": "compiled", "why": f"{MODULE} is installed, built against Pinocchio {version}", "built": True}


def build_note() -> tuple[bool | None, str]:
    """``(built, reason)`` as recorded by the build in the module ``_armtrack_build``
    (``(None, "")`` when the installation predates that record)."""
    try:
        note = importlib.import_module(BUILD_NOTE)
    except ImportError:
        return None, ""
    return bool(getattr(note, "COMPILED", False)), str(getattr(note, "REASON", ""))


def _load() -> tuple[ModuleType | None, str]:
    import pinocchio as pin

    try:
        mod = importlib.import_module(MODULE)
    except ImportError as exc:
        built, reason = build_note()
        if built is False:
            return None, f"the compiled sample period was not built: {reason}"
        return None, f"the compiled sample period ({MODULE}) is not installed ({exc})"
    version = getattr(mod, "PINOCCHIO_VERSION", "?")
    if version != pin.__version__:
        return None, (
            f"the compiled sample period was built against Pinocchio {version} but Pinocchio "
            f"{pin.__version__} is installed (reinstall armtrack to rebuild it)"
        )
    return mod, ""
