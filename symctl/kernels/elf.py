"""The symbols a cached kernel's machine code defines or refers to, read from its ELF symbol
table.

Numba caches a kernel as its object code plus the LLVM bitcode of the same module, and on
loading it parses the bitcode only to list the module's defined functions and globals (and
to keep it, in case a later compile links the kernel in). Parsing costs about 2 ms a kernel,
a few tens of ms a run. The object code holds the same list in its symbol table, which a few
`struct` reads give (`symctl.kernels.loading` then parses the bitcode only if a compile asks
for it). ``tests/kernels/test_loading.py`` compares the two lists on a kernel, a C
callback and two of symctl's kernels.

`symctl.kernels.native` reads the symbols a kernel refers to (`undefined_symbols`), so as to
link it only when every one of them can be resolved: the linker would end the process on a
symbol it cannot find.

Only 64-bit little-endian ELF is read; anything else gives None and the caller keeps
Numba's own path.
"""

from __future__ import annotations

import struct

_MAGIC = b"\x7fELF"
_CLASS64, _LITTLE = 2, 1
_SYMTAB = 2                        # sh_type of a symbol table
_UNDEFINED = 0                     # st_shndx of a symbol only referred to
_OBJECT, _FUNC = 1, 2              # st_info & 0xf: a variable, a function
_SECTION = struct.Struct("<IIQQQQIIQQ")  # name type flags addr offset size link info align entsize
_SYMBOL = struct.Struct("<IBBH")         # name info other shndx (value and size not read)


def defined_symbols(object_code: bytes) -> set[str] | None:
    """Names of the functions and variables `object_code` defines (local ones too, as
    LLVM's module lists them), or None if it is not 64-bit little-endian ELF or is cut."""
    return _symbols(object_code, defined=True)


def undefined_symbols(object_code: bytes) -> set[str] | None:
    """Names of the symbols `object_code` refers to but does not define (the functions and
    variables the linker must find elsewhere), or None as for `defined_symbols`."""
    return _symbols(object_code, defined=False)


def _symbols(object_code: bytes, defined: bool) -> set[str] | None:
    if object_code[:4] != _MAGIC or object_code[4:6] != bytes((_CLASS64, _LITTLE)):
        return None
    try:
        return _read_symbols(object_code, defined)
    except (struct.error, ValueError, IndexError, UnicodeDecodeError):
        return None


def _read_symbols(data: bytes, defined: bool) -> set[str]:
    (sh_offset,) = struct.unpack_from("<Q", data, 0x28)
    sh_entsize, sh_count = struct.unpack_from("<HH", data, 0x3A)
    if sh_entsize < _SECTION.size:
        raise ValueError("section headers too short")
    sections = [_SECTION.unpack_from(data, sh_offset + i * sh_entsize) for i in range(sh_count)]
    names: set[str] = set()
    for section in sections:
        if section[1] != _SYMTAB:
            continue
        offset, size, link, entsize = section[4], section[5], section[6], section[9]
        strings = sections[link][4]
        if entsize < _SYMBOL.size or offset + size > len(data):
            raise ValueError("symbol table out of the file")
        for at in range(offset, offset + size, entsize):
            name, info, _, index = _SYMBOL.unpack_from(data, at)
            if name == 0 or (index == _UNDEFINED) == defined:
                continue
            if defined and info & 0xF not in (_OBJECT, _FUNC):
                continue
            start = strings + name
            names.add(data[start:data.index(b"\0", start)].decode())
    return names
