"""Code version, git hash and device names recorded with every result, dataset record and model."""

from __future__ import annotations

import functools
import os
import platform
import subprocess
from pathlib import Path

from rev2dike import __version__

ROOT = Path(__file__).resolve().parent.parent


@functools.cache
def git_hash() -> str:
    """Short git hash of the source tree ("+dirty" if it has changes), or "unknown" outside git."""
    try:
        h = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short=10", "HEAD"],
                           capture_output=True, text=True, timeout=5)
        if h.returncode != 0:
            return "unknown"
        d = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True, timeout=5)
        return h.stdout.strip() + ("+dirty" if d.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def code_version() -> str:
    """``"<version>+g<hash>"``, the string stored in every output."""
    return f"{__version__}+g{git_hash()}"


def host_cpu() -> str:
    """A readable CPU name with core count, e.g. ``"AMD EPYC 7B13 (2 cores)"``."""
    name = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{name} ({os.cpu_count()} cores)"


DEVICE_ENV = "REV2DIKE_DEVICE"


def requested_device(*given: str | None) -> str:
    """The device asked for, not yet resolved: the first of ``given`` that is set (the sub-command's ``--device``,
    then the global one, ...), else the environment variable ``REV2DIKE_DEVICE``, else ``"auto"``.

    This is the one rule of every command that takes a device; :func:`resolve_device` turns the result into a Warp
    device string."""
    for g in (*given, os.environ.get(DEVICE_ENV)):
        if g is not None and g.strip():
            return g.strip()
    return "auto"


def check_device(requested: str) -> str:
    """``requested`` if it is one of ``auto``, ``cpu``, ``cuda``, ``cuda:N`` (no GPU needed), else InputError."""
    from rev2dike.errors import InputError

    req = requested.strip()
    if not (req in ("auto", "cpu", "cuda") or (req.startswith("cuda:") and req[5:].isdigit())):
        raise InputError("--device", req, "one of auto, cpu, cuda, cuda:N")
    return req


def cuda_device_count() -> int:
    """Number of CUDA devices that Warp sees (0 on a machine without GPU)."""
    return init_warp().get_cuda_device_count()


def resolve_device(requested: str | None = "auto") -> str:
    """Warp device string: ``auto`` picks ``cuda:0`` when Warp sees a GPU, else ``cpu``; ``cuda`` is ``cuda:0``;
    ``cuda:N`` must exist.

    ``None`` (or empty) falls back to the environment variable ``REV2DIKE_DEVICE``, then ``auto``
    (:func:`requested_device`).
    """
    from rev2dike.errors import InputError

    req = check_device(requested_device(requested))
    if req == "cpu":
        return "cpu"
    n = cuda_device_count()
    if req == "auto":
        return "cuda:0" if n > 0 else "cpu"
    idx = 0 if req == "cuda" else int(req[5:])
    if idx >= n:
        raise InputError("--device", req, f"a CUDA device index below {n}" if n else "cpu or auto (no CUDA device found)")
    return f"cuda:{idx}"


def init_warp():
    """Import and initialise Warp, quiet unless the ``rev2dike`` logger is at DEBUG."""
    import logging

    import warp as wp

    if not logging.getLogger("rev2dike").isEnabledFor(logging.DEBUG):
        wp.config.log_level = wp.LOG_ERROR
    wp.init()
    return wp


def device_name(device: str) -> str:
    """Human name of a Warp device: the GPU model for ``cuda:N``, the CPU model for ``cpu``."""
    if device.startswith("cuda"):
        wp = init_warp()
        return f"{wp.get_device(device).name} ({device})"
    return f"cpu: {host_cpu()}"
