"""Ahead-of-time build of the single-trajectory compiled RK4 (numba.pycc), so that ``gyrocompass-sim
simulate`` starts without importing numba (issue 10: a 24 h run in ≤ 0.5 s whole process).

    python -m gyrocompass_sim.core._aot_build [DIR]

writes the extension module ``_rk4_aot`` into DIR (default :func:`default_dir`, a per-user cache
folder named after a hash of the kernel's source, so an edited kernel is never run from a stale
build). :func:`.batch.simulate_compiled` uses it when it is there and falls back to the JIT kernel
otherwise. The module is :func:`._batch_kernel.run_serial_py` compiled ahead of time (the JIT engine runs
the same function as :func:`._batch_kernel.run_serial`), with the sensor's prediction step
(:func:`._present_kernel.present_step_py`, loaded by :mod:`.present`); it needs numpy only. Building
needs numba and a C compiler.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path
from types import ModuleType

MODULE = "_rk4_aot"
SIGNATURE = (
    "void(f8[:], f8[:], f8[:,:], i8, f8[:], f8[:], i8[:], i8[:], i8[:], f8[:], f8[:], f8[:], i8[:], i8[:],"
    " f8[:,:])"
)


def source_tag() -> str:
    """A hash of the sources the module is built from (kernel, this file) and the Python version."""
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256(sys.version.encode())
    for name in ("_batch_kernel.py", "_present_kernel.py", "present.py", "_aot_build.py"):
        digest.update((here / name).read_bytes())
    return digest.hexdigest()[:16]


def default_dir() -> Path:
    """``$GYROCOMPASS_AOT_DIR``, else ``$XDG_CACHE_HOME/gyrocompass_sim/aot-<tag>`` (``~/.cache``)."""
    if os.environ.get("GYROCOMPASS_AOT_DIR"):
        return Path(os.environ["GYROCOMPASS_AOT_DIR"])
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return cache / "gyrocompass_sim" / f"aot-{source_tag()}"


def build(output_dir: str | Path | None = None) -> Path:
    """Compile the module into ``output_dir`` (default :func:`default_dir`); returns the file."""
    import warnings

    os.environ["GYROCOMPASS_VECTOR_256"] = "1"  # portable code: no host-specific vector width
    from numba.pycc import CC

    from ._batch_kernel import run_serial_py
    from ._present_kernel import SIGNATURE as PRESENT_SIGNATURE
    from ._present_kernel import present_step_py

    out = Path(output_dir) if output_dir is not None else default_dir()
    out.mkdir(parents=True, exist_ok=True)
    cc = CC(MODULE)
    cc.output_dir = str(out)
    cc.verbose = False
    cc.export("run_one", SIGNATURE)(run_serial_py)
    cc.export("present_step", PRESENT_SIGNATURE)(present_step_py)  # the sensor's prediction (.present)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numba.pycc is deprecated (still shipped)
        cc.compile()
    (found,) = out.glob(f"{MODULE}*.so") or out.glob(f"{MODULE}*.pyd")
    return found


def load(directory: str | Path | None = None) -> ModuleType | None:
    """The built module from ``directory`` (default :func:`default_dir`), or None if it is not there."""
    import importlib.machinery
    import importlib.util

    folder = Path(directory) if directory is not None else default_dir()
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = folder / f"{MODULE}{suffix}"
        if path.is_file():
            spec = importlib.util.spec_from_file_location(MODULE, path)
            if spec is None or spec.loader is None:
                return None
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            return module
    return None


if __name__ == "__main__":
    print(build(sys.argv[1] if len(sys.argv) > 1 else None))
