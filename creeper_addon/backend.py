"""Which code simulates a rollout: numpy (the reference, always there) or numba (compiled, optional).

`rollout` is the one place that dispatches a rollout to a backend. numba is an optional dependency:
nothing imports it until a rollout asks for the numba backend (or auto, which is numba where it
runs), so the engine installs, runs and passes its tests where numba is absent. The two backends give the same results
(kernel_numba says how exactly); within one backend, results never depend on how a population is
split among workers.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import time

from . import simulate
from .bundled import bundled_model_path
from .controller import Network
from .model import read_model
from .physics import PhysicsParams
from .settings import BACKENDS
from .simulate import ControlParams, Rollout
from .terrain import flat_terrain
from .usercache import user_cache_dir
NUMBA_PIN = "numba==0.68.1"
"""The numba the requirements files pin (with llvmlite 0.50.0): for numpy 1.22 to 2.5."""


COLD_COMPILE_S = 40
"""About how long the kernel takes to compile in a new cache, as announced (measured on the
project's 2-core machine: 29-38 s idle, 39-46 s under load, since the step is inlined)."""
KERNEL_SOURCES = ("kernel_numba.py", "kernel_numba_math.py", "kernel_numba_selfcontact.py",
                  "kernel_numba_step.py", "kernel_numba_style.py", "physics.py", "selfcontact.py")
"""The files whose code or constants the compiled kernel holds (see kernel_cache_dir)."""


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


def kernel_cache_dir(root: str) -> str:
    """The folder in the cache `root` that holds this version's compiled kernel: named by a hash
    of KERNEL_SOURCES. numba invalidates a cached function when its own file changes, not when a
    function it calls from another file does, so a kernel file edited (or updated) alone would
    otherwise run stale code."""
    digest = hashlib.sha256()
    here = os.path.dirname(os.path.abspath(__file__))
    for name in KERNEL_SOURCES:
        with open(os.path.join(here, name), "rb") as f:
            digest.update(f.read())
    return os.path.join(root, "kernel-" + digest.hexdigest()[:16])


def compiling_message(about_s) -> str:
    """The console's one line while the kernel compiles (see warm_up)."""
    return f"compiling the fast kernel (first run only, about {about_s} s)"


def warm_up(choice: str, announce=None) -> float | None:
    """Make the compiled kernel ready in this process, before any rollout (and before worker
    processes fork from it, so that they do not compile it too) if `choice` runs on numba here.
    `announce(about_s)` is called first when that means compiling (a new cache: the first run
    on this machine or after an update). Returns the seconds spent compiling, None if nothing
    was compiled."""
    try:
        if resolve(choice) != "numba":
            return None
    except BackendError:
        return None
    kernel = _load_kernel()
    if kernel.ready():
        return None
    cold = not kernel.cached()
    if cold and announce is not None:
        announce(COLD_COMPILE_S)
    start = time.perf_counter()
    biped, _ = read_model(bundled_model_path("biped"))
    kernel.rollout(biped, None, [flat_terrain()], 0.01)
    return time.perf_counter() - start if cold else None


def numba_available() -> bool:
    """Whether the numba backend can run here (numba imports and compiles on this platform)."""
    return _load_kernel() is not None


def why_not_numba() -> str | None:
    """Why numba cannot run here, None if it can."""
    _load_kernel()
    return _numba_error


def resolve(choice: str) -> str:
    """The backend `choice` (one of BACKENDS) runs on here: "numpy" or "numba"; "auto" is numba
    where it runs, else numpy; BackendError for numba where it cannot run."""
    if choice not in BACKENDS:
        raise BackendError(f"backend {choice!r} is not one of {', '.join(BACKENDS)}")
    if choice == "numpy":
        return "numpy"
    if numba_available():
        return "numba"
    if choice == "auto":
        return "numpy"
    raise BackendError(f"the numba backend cannot run here: {_numba_error}; install it with "
                       f"`pip install {NUMBA_PIN}`, or choose --backend numpy")


def add_argument(parser, default: str | None = "auto") -> None:
    """The --backend option of a command that simulates."""
    parser.add_argument("--backend", choices=BACKENDS, default=default,
                        help="what simulates: numpy, numba (compiled; pip install "
                        f"{NUMBA_PIN}) or auto, numba where it runs, else numpy (default: "
                        f"{default or 'auto, or the run being resumed'})")


def rollout(model, controller, terrains, seconds: float,
            physics: PhysicsParams = PhysicsParams(), control: ControlParams = ControlParams(),
            record_fps: float | None = None, fall_angle: float | None = None,
            end_at_fall: bool = False, backend: str = "auto") -> Rollout:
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
               fall_angle=fall_angle, end_at_fall=end_at_fall)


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
        numba.config.CACHE_DIR = kernel_cache_dir(os.environ["NUMBA_CACHE_DIR"])
        _kernel = importlib.import_module(".kernel_numba", __package__)
    except ModuleNotFoundError as e:
        missing = (e.name or "").split(".")[0]
        _numba_error = (f"{missing} is not installed" if missing in ("numba", "llvmlite")
                        else f"numba does not load ({e})")
    except Exception as e:      # numba refuses this numpy, or its llvmlite does not load
        _numba_error = f"numba does not load ({type(e).__name__}: {e})"
    return _kernel
