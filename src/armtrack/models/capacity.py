"""Memory a Pinocchio model needs, checked before any ``pin.Data`` is created.

A ``pin.Data`` holds workspaces whose size grows as nv³ (measured with Pinocchio 4.1 on
planar arms: 7.5 MB for nv = 50, 40 MB for 100, 277 MB for 200, hence about 2.1 GB for 400
and 31 GB for 1000). A run keeps several (the robot's, the controller's, the observer's, the
simulation's), so a long chain that builds fine can still exhaust the machine. The estimate

    bytes(nv) ≈ 30 nv³ + 1100 nv² + 1 MB

is compared with the memory the operating system reports as available.
"""

from __future__ import annotations

import os
import warnings

from armtrack.errors import UnsupportedRobotError

#: Pinocchio data objects a typical run holds at once (robot, controller, observer, loop, analysis)
DATA_PER_RUN = 5


class ModelSizeWarning(UserWarning):
    """A model whose Pinocchio workspaces take a large share of the available memory."""


def data_bytes(nv: int) -> float:
    """Estimated size of one ``pin.Data`` for a model with ``nv`` velocity coordinates, bytes."""
    return 30.0 * nv**3 + 1100.0 * nv**2 + 1e6


def available_bytes() -> float:
    """Memory available to this process, bytes (``MemAvailable`` on Linux, else free pages)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return float("inf")


#: what to do about a model too large, unless the caller says otherwise
LOCK_REMEDY = "Lock joints (locked_joints / --lock) to reduce nv, or use a machine with more memory"


def check_model_fits(nv: int, what: str, available: float | None = None, remedy: str = LOCK_REMEDY) -> None:
    """Refuse a model whose single ``pin.Data`` would not fit in memory; warn when a run's
    :data:`DATA_PER_RUN` copies would not. ``remedy`` ends the refusal's message.

    Raises:
        UnsupportedRobotError: one ``pin.Data`` is estimated above the available memory.
    """
    available = available_bytes() if available is None else available
    one = data_bytes(nv)
    gb = 1e9
    if one > available:
        raise UnsupportedRobotError(
            f"{what}: a model with nv = {nv} joints needs about {one / gb:.1f} GB per Pinocchio workspace "
            f"(it grows as nv³), and this machine has {available / gb:.1f} GB available; nothing was built. {remedy}"
        )
    if DATA_PER_RUN * one > 0.8 * available:
        warnings.warn(
            f"{what}: a model with nv = {nv} joints needs about {one / gb:.1f} GB per Pinocchio workspace and a "
            f"run keeps about {DATA_PER_RUN} of them ({DATA_PER_RUN * one / gb:.1f} GB); {available / gb:.1f} GB "
            "are available, so a simulation may run out of memory. Lock joints to reduce nv",
            ModelSizeWarning,
            stacklevel=3,
        )


__all__ = ["DATA_PER_RUN", "LOCK_REMEDY", "ModelSizeWarning", "available_bytes", "check_model_fits", "data_bytes"]
