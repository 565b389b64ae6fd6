"""Which code simulates a rollout: numpy (the reference, always there) or numba (compiled, optional).

`rollout` is the one place that dispatches a rollout to a backend. numba is an optional dependency:
nothing imports it until a rollout asks for the numba backend, so the engine
installs, runs and passes its tests where numba is absent. The two backends give the same results
(kernel_numba says how exactly); within one backend, results never depend on how a population is
split among workers.
"""

from __future__ import annotations

import importlib
import os

from . import simulate
from .controller import Network
from .physics import PhysicsParams
from .settings import BACKENDS
from .simulate import ControlParams, Rollout
from .usercache import user_cache_dir
NUMBA_PIN = "numba==0.68.1"
"""The numba the requirements files pin (with llvmlite 0.50.0): for numpy 1.22 to 2.5."""


class BackendError(ValueError):
    """A backend that cannot run here; str() says why and what to do."""


_cache_dir: str | None = None
_kernel = None
_numba_error: str | None = None


def default_cache_dir() -> str:
    """Where compiled code is kept between runs: NUMBA_CACHE_DIR if set, else a per-user cache
    folder (~/.cache/creeper/numba on Linux, ~/Library/Caches/creeper/numba on macOS,
    %LOCALAPPDATA%\\creeper\\numba on Windows)."""
    return os.environ.get("NUMBA_CACHE_DIR") or user_cache_dir("numba")


def set_cache_dir(path: str) -> None:
    """Keep compiled code in `path` (in Blender: the extension's user folder). Takes effect if
    called before the first numba rollout of the process; it is also what a worker process
    started from this one inherits (NUMBA_CACHE_DIR)."""
    global _cache_dir
    _cache_dir = os.fspath(path)
    os.environ["NUMBA_CACHE_DIR"] = _cache_dir


def numba_available() -> bool:
    """Whether the numba backend can run here (numba imports and compiles on this platform)."""
    return _load_kernel() is not None


def why_not_numba() -> str | None:
    """Why numba cannot run here, None if it can."""
    _load_kernel()
    return _numba_error


def resolve(choice: str) -> str:
    """The backend `choice` (one of BACKENDS) runs on here: "numpy" or "numba"; BackendError for
    numba where it cannot run. "auto" is numpy for now: the compiled kernel does not yet record
    the style measures (style.StyleWatch: the champion's speed, tilt, regularity, smoothness)
    that every evaluation reports, so numba runs only when asked for, with no style term on."""
    if choice not in BACKENDS:
        raise BackendError(f"backend {choice!r} is not one of {', '.join(BACKENDS)}")
    if choice in ("numpy", "auto"):
        return "numpy"
    if numba_available():
        return "numba"
    raise BackendError(f"the numba backend cannot run here: {_numba_error}; install it with "
                       f"`pip install {NUMBA_PIN}`, or choose --backend numpy")


def add_argument(parser, default: str | None = "auto") -> None:
    """The --backend option of a command that simulates."""
    parser.add_argument("--backend", choices=BACKENDS, default=default,
                        help="what simulates: numpy, numba (compiled; pip install "
                        f"{NUMBA_PIN}; no style terms, and the champion's speed and tilt go unreported) or auto, "
                        "numpy until the compiled kernel records the style measures (default: "
                        f"{default or 'auto, or the run being resumed'})")


def rollout(model, controller, terrains, seconds: float,
            physics: PhysicsParams = PhysicsParams(), control: ControlParams = ControlParams(),
            record_fps: float | None = None, fall_angle: float | None = None,
            backend: str = "auto") -> Rollout:
    """simulate.rollout on `backend` (see resolve). The numba backend runs controller.Network
    controllers (and None); auto runs any other controller on numpy."""
    name = resolve(backend)
    if name == "numba" and not _compiled_can_drive(controller):
        if backend == "numba":
            raise BackendError(f"the numba backend runs network controllers only, not "
                               f"{type(controller).__name__}")
        name = "numpy"
    run = _load_kernel().rollout if name == "numba" else simulate.rollout
    return run(model, controller, terrains, seconds, physics, control, record_fps=record_fps,
               fall_angle=fall_angle)


def _compiled_can_drive(controller) -> bool:
    return controller is None or isinstance(controller, Network)


def _load_kernel():
    """The kernel_numba module, imported on first use (the one place numba is imported), or
    None where numba is missing or broken (then _numba_error says why)."""
    global _kernel, _numba_error
    if _kernel is not None or _numba_error is not None:
        return _kernel
    os.environ.setdefault("NUMBA_CACHE_DIR", _cache_dir or default_cache_dir())
    try:
        import numba
        numba.config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]
        _kernel = importlib.import_module(".kernel_numba", __package__)
    except ModuleNotFoundError as e:
        missing = (e.name or "").split(".")[0]
        _numba_error = (f"{missing} is not installed" if missing in ("numba", "llvmlite")
                        else f"numba does not load ({e})")
    except Exception as e:      # numba refuses this numpy, or its llvmlite does not load
        _numba_error = f"numba does not load ({type(e).__name__}: {e})"
    return _kernel
