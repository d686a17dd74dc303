"""Export a composed controller for other runtimes: C99 (for a microcontroller loop) or JSON.

Both carry the same tables: the cell boundaries of every state, the values V_j of
every input, and per subsystem sigma its index sets and its allowed-input table
bit-packed as in the controller file (row c = local cell c in C order over the
modeled states; bit v = local input v in C order over J_sigma; ``numpy.packbits``
order: byte ``v >> 3``, mask ``0x80 >> (v & 7)``).

The C interface (``<name>.h``; the default name is ``symctl``)::

    int  symctl_cell_of(const double *x, int32_t *cell);
        /* H: 1 and cell[i] for every state if x is in X (lower index on a shared
           boundary), 0 if x is outside X (or NaN) */
    int  symctl_inputs(const double *x, int32_t *idx, int32_t *count);
        /* C_c(H(x)) of eq. (9), factored: for every subsystem s, count[s] allowed local
           input indices at idx[symctl_index_offset[s] ...] (increasing).  The allowed
           inputs are the Cartesian product: pick one index per subsystem.  idx holds
           SYMCTL_INDEX_BUFFER entries, count SYMCTL_N_SUBSYSTEMS.  Returns
           SYMCTL_IN_DOMAIN (1), SYMCTL_NOT_IN_DOMAIN (0: x in X, some count is 0) or
           SYMCTL_OUTSIDE_X (-1: every count 0). */
    void symctl_input_value(int32_t s, int32_t local, double *u);
        /* writes u_j for j in J_s of local input `local` of subsystem s into u[j] */
    int  symctl_first_input(const double *x, double *u);
        /* the `first` policy: status as symctl_inputs; on 1, u (SYMCTL_N_INPUTS) holds the
           input with the lowest local index of every subsystem */
    int64_t symctl_inputs_flat(const double *x, int64_t *out, int64_t max_out);
        /* C_c(H(x)) enumerated as flat indices over V (C order over all inputs, u_0
           most significant; value index of u_j = (flat / stride_j) % values_j), in the
           order of symctl.use.inputs.InputSet.indices(); writes at most max_out, returns
           the total (saturating at INT64_MAX).  Only generated when |V| < 2**63. */
    int32_t symctl_value(const double *x);
        /* reach specifications only: the steps within which the controller forces the
           target from x, max over the subsystems of their value at H(x) (the tables
           value_s, in the narrowest integer type); -1 if x is outside X or dom C_c.
           A centralized reach controller has nothing to do at a target cell:
           symctl_inputs returns SYMCTL_IN_TARGET (2) there. */

No dynamic memory, no libm, no globals written: the functions are reentrant.

Everything taken from the problem or the file system (names, labels, paths) reaches the C
text only through `c_comment` (printable ASCII, no comment delimiters, no trigraphs) or
`c_string` (escaped), so no name can end a comment or a string and inject code.  Both
files carry the same fingerprint (a hash of their contents), and ``<name>.c`` refuses to
compile (``#error``) beside a ``<name>.h`` of another export; they are written as a pair
(`symctl.files.write_texts`).
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from symctl.bigint import to_text
from symctl.errors import BadInput
from symctl.files import check_directory, write_text, write_texts
from symctl.model.grid import count_of
from symctl.use.controller import Controller
from symctl.version import __version__

FORMATS = ("c", "json", "scs")
NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass
class Exported:
    """Files written by an export, and the size of the tables: the packed allowed inputs,
    and (reach specifications, C and JSON) the value tables in ``value_bytes``."""

    files: list[str]
    table_bytes: int
    value_bytes: int = 0


def _packed(ctl: Controller) -> list[np.ndarray]:
    return [np.packbits(t.allowed, axis=1) for t in ctl.subsystems]


def _value_tables(ctl: Controller) -> list[np.ndarray] | None:
    """The subsystems' value tables in the narrowest signed integer type (reach only)."""
    if not ctl.is_reach:
        return None
    from symctl.kernels.values import value_dtype

    tables = [t.value for t in ctl.subsystems if t.value is not None]
    narrow = value_dtype(max(int(v.max(initial=0)) for v in tables))
    return [v.astype(narrow) for v in tables]


def _flat_strides(values: np.ndarray) -> list[int] | None:
    """C-order strides over V (u_0 most significant), or None when |V| >= 2**63."""
    if count_of(values) >= 2**63:
        return None
    strides = [1] * len(values)
    for j in range(len(values) - 2, -1, -1):
        strides[j] = strides[j + 1] * int(values[j + 1])
    return strides


def check_export(fmt: str, out_dir: str | Path, name: str = "symctl") -> Path:
    """The output directory of an export as a Path, or BadInput for a format other than
    "c" or "json", a name that is not a C identifier, or an output that is not a directory."""
    if fmt not in FORMATS:
        raise BadInput(f"--format {fmt!r}: choose from {', '.join(FORMATS)}")
    if not NAME_RE.match(name) or len(name) > 64:
        raise BadInput(f"--name {name!r}: must be a C identifier (letters, digits, _; at most "
                       "64 characters)")
    return check_directory(out_dir)


def check_controller(ctl: Controller, force: bool = False) -> None:
    """BadInput for a controller that must not be exported: one without subsystems, or
    (unless `force`) one whose domain is empty (it would refuse every state)."""
    if not ctl.subsystems:
        raise BadInput(f"{ctl.path or 'the controller'}: decomposition {ctl.decomposition!r} "
                       "has no subsystem; there is nothing to export")
    if not force and ctl.domain_size() == 0:
        raise BadInput(f"{ctl.path or 'the controller'}: dom C_c of {ctl.decomposition!r} is "
                       "empty, so the exported controller would refuse every state; choose "
                       "another decomposition with -d, or pass --force to export it anyway")


def export(ctl: Controller, fmt: str, out_dir: str | Path, name: str = "symctl",
           force: bool = False) -> Exported:
    """Write the controller's tables as C99 (``name.c`` + ``name.h``), JSON (``name.json``) or
    a SCOTS v0.2 static controller (``name.scs``, `symctl.use.scots`).

    Parameters
    ----------
    ctl : the controller.
    fmt : "c", "json" or "scs".
    out_dir : directory to write into (created if needed).
    name : file stem and C identifier prefix.

    force : export even an empty domain.

    Returns
    -------
    Exported.  BadInput (before anything is written) for what `check_export` and
    `check_controller` refuse.
    """
    out = check_export(fmt, out_dir, name)
    check_controller(ctl, force)
    packed = _packed(ctl)
    values = _value_tables(ctl)
    nbytes = int(sum(p.size for p in packed))
    vbytes = int(sum(v.nbytes for v in values or []))
    if fmt == "scs":
        from symctl.use.scots import export_scs

        return Exported([str(export_scs(ctl, out, name))], nbytes)
    if fmt == "json":
        path = out / f"{name}.json"
        write_text(path, json.dumps(export_json(ctl, packed), indent=1) + "\n")
        return Exported([str(path)], nbytes, vbytes)
    header, source = c_sources(ctl, name, packed)
    h, c = out / f"{name}.h", out / f"{name}.c"
    write_texts([(h, header), (c, source)])
    return Exported([str(c), str(h)], nbytes, vbytes)


# --- JSON ------------------------------------------------------------------------------------

def export_json(ctl: Controller, packed: list[np.ndarray] | None = None) -> dict[str, Any]:
    """The JSON document of `export` (format "symctl-controller-tables", version 1)."""
    packed = packed or _packed(ctl)
    p = ctl.problem
    return {
        "format": "symctl-controller-tables", "version": 1, "symctl_version": __version__,
        "problem": p.name, "decomposition": ctl.decomposition, "controller_file": ctl.path,
        "domain": to_text(ctl.domain_size()),
        "cell_rule": "cell k of state i is the closed interval [boundaries[k], boundaries[k+1]]; "
                     "H(x)_i is the smallest k with x_i <= boundaries[k+1], for boundaries[0] <= "
                     "x_i <= boundaries[-1]; outside that, x is not in X",
        "table_layout": "allowed_bits_hex: rows of row_bytes bytes, one row per local cell (C "
                        "order over shape, i.e. over the modeled states in order); bit v of a "
                        "row (byte v >> 3, mask 0x80 >> (v & 7)) says whether local input v (C "
                        "order over input_shape, i.e. over the subsystem's inputs) is allowed",
        "composition": "C_c(H(x)) = product over subsystems of the allowed local inputs at the "
                       "restriction of H(x) to the subsystem's modeled states (eq. 9)",
        "states": [{"name": n, "lo": float(p.x_lo[i]), "hi": float(p.x_hi[i]),
                    "cells": int(p.cells[i]), "boundaries": p.boundaries[i].tolist()}
                   for i, n in enumerate(p.state_names)],
        "inputs": [{"name": n, "lo": float(p.u_lo[j]), "hi": float(p.u_hi[j]),
                    "values": p.input_grid[j].tolist()} for j, n in enumerate(p.input_names)],
        "specification": ctl.specification.kind,
        "subsystems": [
            {"label": t.label, "modeled": list(t.modeled), "controlled": list(t.controlled),
             "inputs": list(t.inputs), "shape": list(t.shape), "input_shape": list(t.input_shape),
             "domain_size": t.domain_size, "row_bytes": int(bits.shape[1]),
             "allowed_bits_hex": bits.tobytes().hex(),
             **({} if t.value is None else {"value": t.value.astype(int).tolist()})}
            for t, bits in zip(ctl.subsystems, packed, strict=True)
        ],
        **({"value_rule": "reach specifications: value[c] of a subsystem is the number of "
                          "steps within which it forces its part of the target from local "
                          "cell c (-1 outside its domain); the composed controller forces "
                          "the target within the largest of them at H(x)"}
           if ctl.is_reach else {}),
    }


# --- C99 -------------------------------------------------------------------------------------

def _hexf(v: float) -> str:
    return float(v).hex()


def c_comment(text: object) -> str:
    """`text` safe inside a C comment: printable ASCII only (others become ?), and no
    ``*/``, ``/*`` or ``??`` (a trigraph) left."""
    out = "".join(ch if 32 <= ord(ch) < 127 else "?" for ch in str(text))
    while True:
        safer = out.replace("*/", "* /").replace("/*", "/ *").replace("??", "? ?")
        if safer == out:
            return out
        out = safer


def c_string(text: str) -> str:
    """`text` as a C string literal: printable ASCII as is, except quote, backslash and ?
    (trigraphs), escaped; every other byte of its UTF-8 as an octal escape."""
    parts = []
    for byte in text.encode("utf-8"):
        ch = chr(byte)
        if ch in '"\\?':
            parts.append("\\" + ch)
        elif 32 <= byte < 127:
            parts.append(ch)
        else:
            parts.append(f"\\{byte:03o}")
    return '"' + "".join(parts) + '"'


_FINGERPRINT_SLOT = "@FINGERPRINT@"


def _fingerprint(header: str, source: str) -> str:
    """15 hex digits (60 bits, a valid integer in a C preprocessor #if) of the pair."""
    return hashlib.sha256((header + "\0" + source).encode("utf-8")).hexdigest()[:15]


def _array(ctype: str, name: str, items: list[str], per_line: int = 12) -> str:
    lines = [", ".join(items[k:k + per_line]) for k in range(0, len(items), per_line)]
    body = ",\n    ".join(lines)
    return f"static const {ctype} {name}[{len(items)}] = {{\n    {body}\n}};\n"


def c_sources(ctl: Controller, name: str = "symctl",
              packed: list[np.ndarray] | None = None) -> tuple[str, str]:
    """(header, source) of the C99 export; see the module docstring for the interface."""
    packed = packed or _packed(ctl)
    p = ctl.problem
    up = name.upper()
    n, q, m = p.n_states, len(p.input_names), len(ctl.subsystems)
    offsets = np.cumsum([0] + [t.n_inputs for t in ctl.subsystems]).tolist()
    gstrides = _flat_strides(p.values)
    origin = c_comment(f"Generated by symctl {__version__} from {ctl.path or '<memory>'}, "
                       f"problem {p.name}, decomposition {ctl.decomposition} "
                       f"(|dom C_c| = {ctl.domain_size()}).")
    flat_decl = (f"int64_t {name}_inputs_flat(const double *x, int64_t *out, int64_t max_out);\n"
                 if gstrides is not None else
                 "/* symctl_inputs_flat is not generated: |V| >= 2**63 */\n")
    values = _value_tables(ctl)
    ends = values is not None and not ctl.stays   # a centralized reach: done at the target
    reach_defs = "" if values is None else (
        f"#define {up}_HAS_VALUE 1  /* a reach specification ({ctl.specification.kind}): "
        f"{name}_value() */\n"
        + (f"#define {up}_IN_TARGET 2  /* H(x) is a target cell: nothing is required */\n"
           if ends else ""))
    value_decl = "" if values is None else f"""
/* Reach specification: the steps within which the controller forces the target from x (the
 * largest value over the subsystems at H(x)); -1 if x is outside X or dom C_c. */
int32_t {name}_value(const double *x);
"""
    purpose = ("The composed safety controller C_c of eq. (9) (Meyer, Girard, Witrant), refined "
               "to the\n * concrete system by H (Theorem 3): keep x in dom C_c by applying, at "
               f"every step, an input\n * from {name}_inputs(x).")
    if values is not None:
        purpose = (f"A controller of the {ctl.specification.kind} specification, composed as in "
                   "eq. (9) and refined by H\n * (Theorem 3): from x in dom C_c, applying an "
                   f"input from {name}_inputs(x) at every step\n * forces the target within "
                   f"{name}_value(x) steps" + (", and keeps it there." if ctl.stays else
                                               " (then nothing more is required)."))
    in_target_doc = (f" or {up}_IN_TARGET (a target cell: the target is reached, nothing is "
                     "required)" if ends else "")
    header = f"""/* {origin}
 * Do not edit.
 *
 * {purpose}
 * States and inputs are in this order:
 *   states: {c_comment(", ".join(p.state_names))}
 *   inputs: {c_comment(", ".join(p.input_names))}
 *
 * H: cell k of state i is the closed interval [b_k, b_(k+1)]; a point on a boundary shared
 * by two cells is assigned the lower index (any cell containing x is sound).
 */
#ifndef {up}_CONTROLLER_H
#define {up}_CONTROLLER_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {{
#endif

/* This header and {name}.c must come from the same export ({name}.c checks it). */
#define {up}_FINGERPRINT 0x{_FINGERPRINT_SLOT}
extern const char {name}_fingerprint[];

#define {up}_N_STATES {n}
#define {up}_N_INPUTS {q}
#define {up}_N_SUBSYSTEMS {m}
#define {up}_INDEX_BUFFER {offsets[-1]}  /* entries of the idx argument of {name}_inputs */
#define {up}_OUTSIDE_X (-1)
#define {up}_NOT_IN_DOMAIN 0
#define {up}_IN_DOMAIN 1
{reach_defs}
extern const char *const {name}_state_names[{up}_N_STATES];
extern const char *const {name}_input_names[{up}_N_INPUTS];
/* subsystem s's allowed indices start at idx[{name}_index_offset[s]] */
extern const int32_t {name}_index_offset[{up}_N_SUBSYSTEMS];

/* H(x): returns 1 and fills cell[{up}_N_STATES] if x is in X, else 0. */
int {name}_cell_of(const double *x, int32_t *cell);

/* C_c(H(x)), one list of allowed local input indices per subsystem (their product is
 * the allowed set).  idx: {up}_INDEX_BUFFER entries, count: {up}_N_SUBSYSTEMS entries.
 * Returns {up}_IN_DOMAIN, {up}_NOT_IN_DOMAIN or {up}_OUTSIDE_X{in_target_doc}. */
int {name}_inputs(const double *x, int32_t *idx, int32_t *count);

/* Write u_j, for j in J_s, of local input index `local` of subsystem s into u[j]. */
void {name}_input_value(int32_t s, int32_t local, double *u);

/* The `first` policy: status as {name}_inputs; on {up}_IN_DOMAIN, u[{up}_N_INPUTS] holds the
 * input made of every subsystem's lowest allowed local index. */
int {name}_first_input(const double *x, double *u);

/* C_c(H(x)) as flat indices over V (C order over all inputs, u_0 most significant);
 * writes at most max_out of them, returns how many there are (saturating). */
{flat_decl}{value_decl}
#ifdef __cplusplus
}}
#endif

#endif /* {up}_CONTROLLER_H */
"""
    parts = [f"/* {origin}\n * Do not edit.  Interface and semantics: {name}.h */\n",
             f'#include "{name}.h"\n\n',
             f"#if !defined({up}_FINGERPRINT) || {up}_FINGERPRINT != 0x{_FINGERPRINT_SLOT}\n"
             f'#error "{name}.h is not the header of this {name}.c (their fingerprints differ): '
             f'export both files again"\n#endif\n',
             f'const char {name}_fingerprint[] = "{_FINGERPRINT_SLOT}";\n\n',
             "/* ---- grid: cell boundaries (exact, as C99 hex floats) and input values ---- */\n"]
    for i, b in enumerate(p.boundaries):
        parts.append(f"/* {c_comment(p.state_names[i])}: [{p.x_lo[i]!r}, {p.x_hi[i]!r}], "
                     f"{int(p.cells[i])} cells */\n")
        parts.append(_array("double", f"bounds_{i}", [_hexf(v) for v in b], 4))
    parts.append(_array("double *const", "bounds", [f"bounds_{i}" for i in range(n)]))
    parts.append(_array("int32_t", "n_cells", [str(int(c)) for c in p.cells]))
    for j, v in enumerate(p.input_grid):
        parts.append(f"/* {c_comment(p.input_names[j])} */\n")
        parts.append(_array("double", f"values_{j}", [_hexf(x) for x in v], 4))
    parts.append(_array("double *const", "values", [f"values_{j}" for j in range(q)]))
    if gstrides is not None:
        parts.append(_array("int64_t", "flat_stride", [f"INT64_C({s})" for s in gstrides]))
    parts.append("\n/* ---- subsystems: index sets and bit-packed allowed-input tables ---- */\n")
    rows = []
    for s, (t, bits) in enumerate(zip(ctl.subsystems, packed, strict=True)):
        ctrl = [p.state_names[i] for i, c in zip(t.modeled, t.controlled, strict=True) if c]
        parts.append("/* " + c_comment(
            f"subsystem {s} ({t.label}): modeled "
            f"{', '.join(p.state_names[i] for i in t.modeled)}; controlled {', '.join(ctrl)}; "
            f"inputs {', '.join(p.input_names[j] for j in t.inputs)}; "
            f"|dom| = {t.domain_size} of {count_of(t.shape)} cells") + " */\n")
        parts.append(_array("int32_t", f"modeled_{s}", [str(i) for i in t.modeled]))
        parts.append(_array("int32_t", f"strides_{s}", [str(int(v)) for v in t.strides]))
        parts.append(_array("int32_t", f"inputs_{s}", [str(j) for j in t.inputs]))
        parts.append(_array("int32_t", f"input_shape_{s}", [str(v) for v in t.input_shape]))
        parts.append(_array("uint8_t", f"bits_{s}", [f"0x{b:02x}" for b in bits.ravel()], 16))
        if values is not None:
            parts.append("/* steps to go per local cell (-1: not in the domain) */\n")
            parts.append(_array(_CTYPES[values[s].dtype.itemsize], f"value_{s}",
                                [str(int(v)) for v in values[s]], 16))
        rows.append(f"    {{{len(t.modeled)}, modeled_{s}, strides_{s}, {len(t.inputs)}, "
                    f"inputs_{s}, input_shape_{s}, {t.n_inputs}, {bits.shape[1]}, bits_{s}}}")
    parts.append("""
struct table {
    int32_t d;                 /* number of modeled states */
    const int32_t *modeled;    /* their global indices */
    const int32_t *strides;    /* C-order strides of the local cell index */
    int32_t q;                 /* number of inputs of the subsystem */
    const int32_t *inputs;     /* their global indices */
    const int32_t *input_shape;
    int32_t n_inputs;          /* |U_s| */
    int32_t row_bytes;
    const uint8_t *bits;       /* n_cells x row_bytes, numpy.packbits order */
};

""")
    parts.append(f"static const struct table tables[{m}] = {{\n" + ",\n".join(rows) + "\n};\n\n")
    names_s = ", ".join(c_string(s) for s in p.state_names)
    names_u = ", ".join(c_string(s) for s in p.input_names)
    parts.append(f"const char *const {name}_state_names[{up}_N_STATES] = {{{names_s}}};\n")
    parts.append(f"const char *const {name}_input_names[{up}_N_INPUTS] = {{{names_u}}};\n")
    parts.append(f"const int32_t {name}_index_offset[{up}_N_SUBSYSTEMS] = "
                 f"{{{', '.join(str(o) for o in offsets[:-1])}}};\n")
    functions = _C_FUNCTIONS.replace("/*TARGET*/\n", _C_TARGET if ends else "")
    if values is not None:
        ctype = _CTYPES[values[0].dtype.itemsize]
        parts.append(f"static const {ctype} *const value_tables[{m}] = "
                     f"{{{', '.join(f'value_{s}' for s in range(m))}}};\n")
        functions += _C_VALUE
    parts.append(functions.replace("PFX_", f"{name}_").replace("PFXU_", f"{up}_"))
    if gstrides is not None:
        parts.append(_C_FLAT.replace("PFX_", f"{name}_").replace("PFXU_", f"{up}_"))
    source = "".join(parts)
    fingerprint = _fingerprint(header, source)
    return (header.replace(_FINGERPRINT_SLOT, fingerprint),
            source.replace(_FINGERPRINT_SLOT, fingerprint))


_CTYPES = {1: "int8_t", 2: "int16_t", 4: "int32_t", 8: "int64_t"}

_C_TARGET = """    if (status == PFXU_NOT_IN_DOMAIN && PFX_value(x) == 0) {
        status = PFXU_IN_TARGET;  /* a target cell: the target is reached */
    }
"""

_C_VALUE = """
int32_t PFX_value(const double *x)
{
    int32_t cell[PFXU_N_STATES];
    int32_t s, worst = 0;
    if (!PFX_cell_of(x, cell)) {
        return -1;
    }
    for (s = 0; s < PFXU_N_SUBSYSTEMS; ++s) {
        int32_t v = (int32_t)value_tables[s][local_cell(&tables[s], cell)];
        if (v < 0) {
            return -1;
        }
        if (v > worst) {
            worst = v;
        }
    }
    return worst;
}
"""


_C_FUNCTIONS = """
/* smallest k in [0, n) with v <= b[k+1]; the caller checked b[0] <= v <= b[n] */
static int32_t cell_index(const double *b, int32_t n, double v)
{
    int32_t lo = 0, hi = n - 1;
    while (lo < hi) {
        int32_t mid = lo + (hi - lo) / 2;
        if (v <= b[mid + 1]) {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    return lo;
}

int PFX_cell_of(const double *x, int32_t *cell)
{
    int32_t i;
    for (i = 0; i < PFXU_N_STATES; ++i) {
        if (!(x[i] >= bounds[i][0] && x[i] <= bounds[i][n_cells[i]])) {
            return 0;
        }
    }
    for (i = 0; i < PFXU_N_STATES; ++i) {
        cell[i] = cell_index(bounds[i], n_cells[i], x[i]);
    }
    return 1;
}

static int64_t local_cell(const struct table *t, const int32_t *cell)
{
    int64_t c = 0;
    int32_t k;
    for (k = 0; k < t->d; ++k) {
        c += (int64_t)cell[t->modeled[k]] * t->strides[k];
    }
    return c;
}

int PFX_inputs(const double *x, int32_t *idx, int32_t *count)
{
    int32_t cell[PFXU_N_STATES];
    int32_t s, v;
    int status = PFXU_IN_DOMAIN;
    if (!PFX_cell_of(x, cell)) {
        for (s = 0; s < PFXU_N_SUBSYSTEMS; ++s) {
            count[s] = 0;
        }
        return PFXU_OUTSIDE_X;
    }
    for (s = 0; s < PFXU_N_SUBSYSTEMS; ++s) {
        const struct table *t = &tables[s];
        const uint8_t *row = t->bits + local_cell(t, cell) * t->row_bytes;
        int32_t *out = idx + PFX_index_offset[s];
        int32_t k = 0;
        for (v = 0; v < t->n_inputs; ++v) {
            if (row[v >> 3] & (0x80u >> (v & 7))) {
                out[k++] = v;
            }
        }
        count[s] = k;
        if (k == 0) {
            status = PFXU_NOT_IN_DOMAIN;
        }
    }
/*TARGET*/
    return status;
}

void PFX_input_value(int32_t s, int32_t local, double *u)
{
    const struct table *t = &tables[s];
    int32_t m;
    for (m = t->q - 1; m >= 0; --m) {
        int32_t j = t->inputs[m];
        u[j] = values[j][local % t->input_shape[m]];
        local /= t->input_shape[m];
    }
}

int PFX_first_input(const double *x, double *u)
{
    int32_t idx[PFXU_INDEX_BUFFER];
    int32_t count[PFXU_N_SUBSYSTEMS];
    int32_t s;
    int status = PFX_inputs(x, idx, count);
    if (status == PFXU_IN_DOMAIN) {
        for (s = 0; s < PFXU_N_SUBSYSTEMS; ++s) {
            PFX_input_value(s, idx[PFX_index_offset[s]], u);
        }
    }
    return status;
}
"""

_C_FLAT = """
static int64_t flat_part(int32_t s, int32_t local)
{
    const struct table *t = &tables[s];
    int64_t f = 0;
    int32_t m;
    for (m = t->q - 1; m >= 0; --m) {
        f += (int64_t)(local % t->input_shape[m]) * flat_stride[t->inputs[m]];
        local /= t->input_shape[m];
    }
    return f;
}

int64_t PFX_inputs_flat(const double *x, int64_t *out, int64_t max_out)
{
    int32_t idx[PFXU_INDEX_BUFFER];
    int32_t count[PFXU_N_SUBSYSTEMS];
    int32_t pos[PFXU_N_SUBSYSTEMS];
    int64_t total = 1, written = 0;
    int32_t s;
    if (PFX_inputs(x, idx, count) != PFXU_IN_DOMAIN) {
        return 0;
    }
    for (s = 0; s < PFXU_N_SUBSYSTEMS; ++s) {
        pos[s] = 0;
        if (total > INT64_MAX / count[s]) {
            total = INT64_MAX;
        } else if (total != INT64_MAX) {
            total *= count[s];
        }
    }
    while (written < max_out && written < total) {
        int64_t f = 0;
        for (s = 0; s < PFXU_N_SUBSYSTEMS; ++s) {
            f += flat_part(s, idx[PFX_index_offset[s] + pos[s]]);
        }
        out[written++] = f;
        for (s = PFXU_N_SUBSYSTEMS - 1; s >= 0; --s) {  /* odometer, last subsystem fastest */
            if (++pos[s] < count[s]) {
                break;
            }
            pos[s] = 0;
        }
    }
    return total;
}
"""
