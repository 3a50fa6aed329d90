"""The MPC's prediction step (baselines/mpc.py, docs/controllers.md#mpc): one classical RK4 sub-step of
the oracle model with its Jacobians, SX-expanded and compiled to C once (gcc), kept on disk by the
hash of its source and loaded with ``casadi.external``."""

from __future__ import annotations

__all__ = ["compiled_step"]


def _cache_dir():
    """Where the compiled prediction step is kept (baselines/__pycache__, else the temp folder)."""
    import os
    import tempfile
    from pathlib import Path

    for d in (Path(__file__).resolve().parent / "__pycache__", Path(tempfile.gettempdir()) / "sc_gym_mpc"):
        try:
            d.mkdir(parents=True, exist_ok=True)
            if os.access(d, os.W_OK):
                return d
        except OSError:
            continue
    return None


#: compiled step functions of this process, by the hash of their C source
_STEPS: dict = {}


def compiled_step(ca, om):
    """``step(y, U, p, h) -> (y_next, dy_next/dy, dy_next/dU)``: one classical RK4 sub-step of length
    h (tau) of the oracle model ``om`` and its Jacobians, SX-expanded.  Compiled to C once (gcc, kept
    in :func:`_cache_dir` by the hash of its source) and loaded with ``casadi.external``; without a C
    compiler, CasADi's virtual machine evaluates it (a median MPC step of 14 ms against 3.5 ms).  Returns (function, compiled?)."""
    import hashlib
    import os
    import shutil
    import subprocess

    y = ca.SX.sym("y", om.n_y)
    U = ca.SX.sym("U")
    p = ca.SX.sym("p", 6)
    h = ca.SX.sym("h")
    k1 = om.rhs(y, U, p)[0]
    k2 = om.rhs(y + 0.5 * h * k1, U, p)[0]
    k3 = om.rhs(y + 0.5 * h * k2, U, p)[0]
    k4 = om.rhs(y + h * k3, U, p)[0]
    yn = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    f = ca.Function("mpc_step", [y, U, p, h], [yn, ca.jacobian(yn, y), ca.jacobian(yn, U)])
    cc = shutil.which("gcc") or shutil.which("cc")
    folder = _cache_dir()
    if cc is None or folder is None:
        return f, False
    gen = ca.CodeGenerator("mpc_step_src.c", {"with_header": False})
    gen.add(f)
    src = gen.dump()
    key = hashlib.sha256(src.encode()).hexdigest()[:16]
    if key in _STEPS:
        return _STEPS[key], True
    so = folder / f"mpc_step_{key}.so"
    if not so.exists():
        # per-process names, then an atomic rename: parallel builds (evaluation workers) never clash
        # and never load half a file
        c_file = folder / f"mpc_step_{key}.{os.getpid()}.c"
        tmp = folder / f"mpc_step_{key}.{os.getpid()}.so"
        try:
            c_file.write_text(src)
            subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(tmp), str(c_file), "-lm"], check=True,
                           capture_output=True, timeout=300)
            tmp.replace(so)
        except (OSError, subprocess.SubprocessError):
            tmp.unlink(missing_ok=True)
            return f, False
        finally:
            c_file.unlink(missing_ok=True)
    step = ca.external("mpc_step", str(so))
    _STEPS[key] = step
    return step, True
