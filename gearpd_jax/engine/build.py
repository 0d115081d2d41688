"""The native contact kernel: build, load and register (CPU only).

``contacts.cc`` evaluates every particle–particle and particle–wall contact of one step in one
loop (what LIGGGHTS does) and is called from jitted code as an XLA FFI custom call. It is
compiled on first use with the system C++ compiler (``$CXX``, else ``g++``/``c++``; C++20) against
jaxlib's FFI headers and cached in ``$GEARPD_NATIVE_DIR`` (default
``~/.cache/gearpd_jax/native``), keyed by the source, the jaxlib version, the compiler flags and
this CPU. Without a compiler the library falls back to the pure-JAX kernel (same results,
slower) and says so once.

Selection (``kernel`` of :func:`gearpd_jax.rollout.resolve_backend`, or the environment variable ``GEARPD_KERNEL``): ``"native"`` (raise
if it cannot be built), ``"jax"`` (the pure-JAX reference), ``"auto"`` (default: native on the
CPU backend when it builds, else jax).
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import warnings

_CC = os.path.join(os.path.dirname(__file__), "cc")
_SRC = os.path.join(_CC, "contacts.cc")  # the translation unit; it includes the other sources
# -mprefer-vector-width=512: the pair loop's contact law runs in SIMD lanes (8 contacts at a time);
# with AVX-512 one register holds all 8 doubles (measured +13-20 % on a settled 1 mm bed,
# docs/performance.md); without AVX-512 the flag does nothing.
_FLAGS = ["-O3", "-march=native", "-mprefer-vector-width=512", "-fno-math-errno", "-std=c++20",
          "-shared", "-fPIC", "-w"]
KERNELS = ("Contacts", "Block", "BlockJvp", "Rebuild")  # handler symbols Gearpd<Kernel>F64 / F32


def target(kernel: str, dtype) -> str:
    """The registered FFI target name of ``kernel`` (one of :data:`KERNELS`) for ``dtype``."""
    import numpy as np

    bits = {"float64": "64", "float32": "32"}[np.dtype(dtype).name]
    return f"gearpd_{kernel.lower()}_f{bits}"


_STATE: dict = {}


def _cpu_id() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith(("flags", "Features", "model name")):
                    return line
    except OSError:
        pass
    return platform.processor()


def _compiler():
    for c in (os.environ.get("CXX"), "g++", "c++", "clang++"):
        if c and shutil.which(c):
            return c
    return None


def library_path() -> str | None:
    """Path of the compiled kernel, building it if needed; None (with the reason kept) if not."""
    if "path" in _STATE:
        return _STATE["path"]
    import jax
    import jaxlib

    cxx = _compiler()
    if cxx is None:
        _STATE.update(path=None, reason="no C++ compiler found (set CXX)")
        return None
    from gearpd_jax.engine.layout import header  # noqa: PLC0415

    layout = header()
    src = b""
    for name in sorted(os.listdir(_CC)):
        if name.endswith((".h", ".cc")):
            with open(os.path.join(_CC, name), "rb") as fh:
                src += name.encode() + b"\0" + fh.read()
    key = hashlib.sha256(b"\0".join([src, layout.encode(), jaxlib.__version__.encode(),
                                     " ".join(_FLAGS).encode(),
                                     cxx.encode(), _cpu_id().encode(),
                                     platform.machine().encode()])).hexdigest()[:16]
    cache = os.environ.get("GEARPD_NATIVE_DIR",
                           os.path.join(os.path.expanduser("~"), ".cache", "gearpd_jax", "native"))
    path = os.path.join(cache, f"contacts-{key}.so")
    if not os.path.exists(path):
        try:
            os.makedirs(cache, exist_ok=True)
            fd, tmp = tempfile.mkstemp(suffix=".so", dir=cache)
            os.close(fd)
            with tempfile.TemporaryDirectory() as gen:
                with open(os.path.join(gen, "gearpd_layout.h"), "w") as fh:
                    fh.write(layout)
                cmd = [cxx, *_FLAGS, f"-I{jax.ffi.include_dir()}", f"-I{gen}", f"-I{_CC}", _SRC,
                       "-o", tmp]
                proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                os.unlink(tmp)
                _STATE.update(path=None, reason=f"compiling the kernel failed: {proc.stderr[-2000:]}")
                return None
            os.replace(tmp, path)  # atomic: concurrent builders never load a half-written file
        except OSError as e:
            _STATE.update(path=None, reason=f"building the kernel failed: {e}")
            return None
    _STATE["path"] = path
    return path


def available() -> bool:
    """Build (once), load and register the kernel; True when it can be called."""
    if "ok" in _STATE:
        return _STATE["ok"]
    path = library_path()
    ok = False
    if path is not None:
        import ctypes

        import jax

        try:
            lib = ctypes.cdll.LoadLibrary(path)
            for name in KERNELS:
                for dtype, bits in (("float64", "64"), ("float32", "32")):
                    jax.ffi.register_ffi_target(target(name, dtype),
                                                jax.ffi.pycapsule(getattr(lib, f"Gearpd{name}F{bits}")),
                                                platform="cpu")
            _STATE["lib"] = lib
            ok = True
        except (OSError, AttributeError) as e:
            _STATE["reason"] = f"loading the kernel failed: {e}"
    _STATE["ok"] = ok
    return ok


def reason() -> str:
    """Why the native kernel is not available ('' when it is)."""
    return "" if available() else _STATE.get("reason", "unknown")


CHOICES = ("auto", "native", "jax")


def check_kernel_env() -> str:
    """The value of ``GEARPD_KERNEL`` ('auto' when unset); ``ValueError`` naming the variable for
    any other value than :data:`CHOICES` (checked by the command line before anything runs)."""
    value = os.environ.get("GEARPD_KERNEL", "auto")
    if value not in CHOICES:
        raise ValueError(f"GEARPD_KERNEL: expected one of {', '.join(CHOICES)}, got {value!r}")
    return value


def request(kernel: str) -> tuple[str, str]:
    """The kernel asked for, after ``GEARPD_KERNEL`` overrides ``"auto"``, and where the request
    came from (``"kernel='native'"`` or ``"GEARPD_KERNEL=native"``: for error messages)."""
    if kernel == "auto" and os.environ.get("GEARPD_KERNEL"):
        requested = check_kernel_env()
        source = f"GEARPD_KERNEL={requested}"
    else:
        requested, source = kernel, f"kernel={kernel!r}"
    if requested not in CHOICES:
        raise ValueError(f"kernel: expected one of {', '.join(map(repr, CHOICES))}, got {requested!r}")
    return requested, source


def resolve(kernel: str) -> str:
    """``"native"`` or ``"jax"`` for a requested kernel (see the module docstring)."""
    import jax

    requested, source = request(kernel)
    if requested == "jax":
        return "jax"
    cpu = jax.default_backend() == "cpu"
    if requested == "native":
        if not cpu:
            raise ValueError(f"{source}: the native kernel runs on the CPU backend only "
                             f"(this is {jax.default_backend()}); use 'jax' or 'auto'")
        if not available():
            raise ValueError(f"{source}: the native kernel is not available: {reason()}; "
                             "use 'jax' (the pure-JAX kernel, same results) or 'auto'")
        return "native"
    if cpu and available():
        return "native"
    if cpu and not _STATE.get("warned"):
        _STATE["warned"] = True
        warnings.warn(f"gearpd_jax: native contact kernel unavailable ({reason()}); "
                      "using the pure-JAX kernel (slower)", RuntimeWarning, stacklevel=2)
    return "jax"
