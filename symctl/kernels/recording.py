"""Recording what Numba compiled, for calls without Numba (`symctl.kernels.native`).

Imported only once Numba runs. A record is written only when three descriptions of the
call agree: the argument types as `native.arg_key` reads them from the values, Numba's
types of the same call, and the LLVM arguments of the compiled native function (their
count and scalar types). Any disagreement, a return value other than nothing, a bool or
64-bit numbers, or object code whose bytes cannot be had, and no record is written: the
kernel keeps running through Numba.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numba.core import types
from numba.np.numpy_support import from_dtype

from symctl.kernels import native
from symctl.kernels.loading import OBJECT_CODE

_LLVM = {"p": "ptr", "i8": "i8", "i16": "i16", "i32": "i32", "i64": "i64", "float": "float",
         "double": "double"}


def record_kernel(dispatcher: Any, args: tuple[object, ...], key: native.Key,
                  path: Path) -> bool:
    """Record the overload `dispatcher` ran for `args` (of type `key`) at `path`; True if
    written. A record only saves time, so nothing here may fail a run: any error of Numba's
    internals (another version's, say) means no record."""
    try:
        return _record_kernel(dispatcher, args, key, path)
    except Exception:  # a record is an optimisation: never the reason a run fails
        return False


def _record_kernel(dispatcher: Any, args: tuple[object, ...], key: native.Key,
                   path: Path) -> bool:
    sig = tuple(dispatcher.typeof_pyval(a) for a in args)
    cres = dispatcher.overloads.get(sig)
    if cres is None or len(sig) != len(key) or len(cres.signature.args) != len(key):
        return False
    if not all(_matches(t, k) for t, k in zip(sig, key, strict=True)):
        return False
    ret = return_spec(cres.signature.return_type, cres.target_context)
    kinds = [kind for k in key for kind in native.flat_kinds(k)]
    symbol = cres.fndesc.llvm_func_name
    code = object_code(cres.library)
    if ret is None or code is None or llvm_arguments(cres.library, symbol) != \
            ["ptr", "ptr", *(_LLVM[k] for k in kinds)]:
        return False
    native.write_record(path, native.Record(symbol, kinds, ret, "", code))
    return True


def record_function(cfunc: Any, path: Path) -> bool:
    """Record a compiled C callback (a reach function: Numba's ``CFunc``) at `path`; True if
    written (never raises, as `record_kernel`)."""
    try:
        code = object_code(cfunc._library)
        if code is None:
            return False
        native.write_record(path, native.Record(cfunc.native_name, [], [],
                                                function_type(cfunc), code))
        return True
    except Exception:  # a record is an optimisation: never the reason a run fails
        return False


def function_type(cfunc: Any) -> str:
    """The text of Numba's type of a C callback as a kernel argument (``FunctionType[...]``)."""
    from numba import typeof

    return str(typeof(cfunc))  # type: ignore[no-untyped-call]


def object_code(library: Any) -> bytes | None:
    """The object code of a compiled or loaded Numba library, or None."""
    code = getattr(library, OBJECT_CODE, None) or getattr(library, "_compiled_object", None)
    if code is None:
        try:
            code = library.serialize_using_object_code()[2][0]
        except (RuntimeError, ValueError, AttributeError, IndexError, TypeError):
            return None
    return bytes(code) if isinstance(code, bytes | bytearray) else None


def llvm_arguments(library: Any, symbol: str) -> list[str] | None:
    """The LLVM types of `symbol`'s arguments in `library`'s module, or None."""
    for module in (getattr(library, "_final_module", None), _linking_module(library)):
        if module is None:
            continue
        try:
            fn = module.get_function(symbol)
        except (NameError, AttributeError):
            continue
        return [str(a.type) for a in fn.arguments]
    return None


def _linking_module(library: Any) -> Any:
    try:
        return library._get_module_for_linking()
    except (RuntimeError, AttributeError):
        return None


_RETURN_LLVM = {"?": "i8", "i": "i64", "d": "double"}


def return_spec(ty: Any, context: Any) -> list[str] | None:
    """How `native.NativeCall` reads a return of Numba type `ty`, or None if it cannot: the
    LLVM type Numba's data model returns must be the one `native._result` reads."""
    if ty == types.none:
        return []
    if isinstance(ty, types.BaseTuple) and not isinstance(ty, types.BaseNamedTuple):
        found = [_scalar(t) for t in getattr(ty, "types", ())]
        members = [m for m in found if m is not None]
        if not members or len(members) != len(found):
            return None
        llvm = [_RETURN_LLVM[m] for m in members]
        spec = ["T", *members]
        expected = {f"[{len(llvm)} x {llvm[0]}]" if len(set(llvm)) == 1 else "",
                    "{" + ", ".join(llvm) + "}"}
    else:
        one = _scalar(ty)
        if one is None:
            return None
        spec, expected = [one], {_RETURN_LLVM[one]}
    model = context.data_model_manager[ty]
    return spec if str(model.get_return_type()) in expected else None


def _scalar(ty: Any) -> str | None:
    if ty == types.boolean:
        return "?"
    if isinstance(ty, types.Integer) and getattr(ty, "bitwidth", 0) == 64:
        return "i"
    if ty == types.float64:
        return "d"
    return None


def _matches(ty: Any, key: native.Key) -> bool:
    """Numba's type `ty` of an argument is the one `key` stands for."""
    tag = key[0]
    if tag == "a":
        return bool(ty == types.Array(from_dtype(np.dtype(key[1])), key[2], "C"))
    if tag == "s":
        return bool(ty == from_dtype(np.dtype(key[1])))
    if tag == "F":
        return isinstance(ty, types.FunctionType) and str(ty) == key[1]
    if tag == "T":
        members = key[1]
        if not isinstance(ty, types.BaseTuple) or isinstance(ty, types.BaseNamedTuple):
            return False
    else:
        members = key[2]
        cls = getattr(ty, "instance_class", None)
        if not isinstance(ty, types.BaseNamedTuple) or cls is None or \
                f"{cls.__module__}.{cls.__qualname__}" != key[1]:
            return False
    return len(ty.types) == len(members) and all(
        _matches(t, k) for t, k in zip(ty.types, members, strict=True))
