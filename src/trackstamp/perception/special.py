"""scipy's own ``ndtr`` and ``expit`` (double precision), callable from numba kernels.

Why: the motion detector's kernels must give scipy's values bit for bit, and libm's ``erf``
differs from scipy's ``ndtr`` in the last bit, so until session 9 the normal CDF and the
logistic stayed two vectorised ufunc calls between compiled steps, with the Python around them.
scipy exports the scalar C functions behind those ufuncs in ``scipy.special.cython_special``;
their addresses are registered with LLVM under fixed symbol names, so a kernel declares them as
external functions and keeps ``cache=True`` (the cached code is linked by name in each
process, after this module has registered the symbols). ``AVAILABLE`` is False when this scipy
does not export them with the expected C signature; callers then use the ufuncs.
"""

from __future__ import annotations

import ctypes

from llvmlite import binding as llvm
from numba import types
from numba.extending import get_cython_function_address

__all__ = ["AVAILABLE", "ndtr", "expit"]

_SIGNATURE = b"double (double, int __pyx_skip_dispatch)"


def _address(candidates: tuple[str, ...]) -> int | None:
    """The address of the first ``cython_special`` export among ``candidates`` whose C
    signature is ``double f(double, int)`` (fused exports are numbered per type); None if none."""
    try:
        import scipy.special.cython_special as cs

        capi = cs.__pyx_capi__
    except (ImportError, AttributeError):
        return None
    get_name = ctypes.pythonapi.PyCapsule_GetName
    get_name.restype = ctypes.c_char_p
    get_name.argtypes = [ctypes.py_object]
    for name in candidates:
        cap = capi.get(name)
        if cap is not None and get_name(cap) == _SIGNATURE:
            return get_cython_function_address("scipy.special.cython_special", name)
    return None


_NDTR = _address(("__pyx_fuse_1ndtr", "__pyx_fuse_0ndtr", "ndtr"))
_EXPIT = _address(("__pyx_fuse_0expit", "__pyx_fuse_1expit", "expit"))
AVAILABLE = _NDTR is not None and _EXPIT is not None
if AVAILABLE:
    llvm.add_symbol("trackstamp_scipy_ndtr", _NDTR)
    llvm.add_symbol("trackstamp_scipy_expit", _EXPIT)

ndtr = types.ExternalFunction("trackstamp_scipy_ndtr", types.float64(types.float64, types.intc))
"""``scipy.special.ndtr`` of one float64 (second argument 0); only when ``AVAILABLE``."""
expit = types.ExternalFunction("trackstamp_scipy_expit", types.float64(types.float64, types.intc))
"""``scipy.special.expit`` of one float64 (second argument 0); only when ``AVAILABLE``."""
