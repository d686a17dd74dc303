"""Names of the on-disk HDF5 layout, in one place (format_version 3).

Layout (all plain HDF5: datasets and attributes, no pickles, no links; the user block
holds a checksum of the rest, `IMAGE_MAGIC`)::

    /                      attrs: format_version, kind ("abstraction"|"controller"),
                                  symctl_version, problem_name, problem_file,
                                  problem_text (the YAML, for provenance and reloading),
                                  override_cells, override_values (0 = none),
                                  content_sha256 (hex SHA-256 of everything else, see
                                  `symctl.io.tree.content_hash`)
    /states                names (utf-8), lo, hi, cells, boundaries (flat), boundary_offsets
    /inputs                names, lo, hi, values, grid (flat V_j), grid_offsets
    /decompositions        (creation order = file order of the decompositions)
    /decompositions/<name> attrs: domain (exact |dom C_c| as a decimal string, controller
                                  files only), cells_total (|P| as a decimal string),
                                  n_subsystems
      /<k:03d>             one group per subsystem, in file order; attrs: label, domain_size,
                           sweeps; datasets:
                             modeled (I_sigma), controlled (mask of I^c in I_sigma),
                             inputs (J_sigma), shape, input_shape   -- always
                             succ_lo, succ_hi [cells, inputs, dims], out [cells, inputs]
                                                                    -- abstraction (kept)
                             allowed_bits [cells, ceil(inputs/8)] (numpy.packbits, big bit
                             order, along inputs), domain [cells]   -- controller

Cells are flat C-order indices over `shape` (the modeled states in I_sigma
order); inputs are flat C-order indices over `input_shape`.  An empty successor
range along a dimension is stored as lo > hi (and its pair is Out).

Version 2 added the content hash, version 3 the value tables of reach specifications:
per controller subsystem ``value`` [cells] (steps to go, -1 outside the domain) and
``after`` [cells, inputs] (the largest value over each allowed pair's successor box, -1
for the others), in the narrowest signed integer type, and per decomposition the attribute
``steps`` (the worst case over the domain).  Files of versions 1 and 2 (no hash, or no
value tables) are refused with a message saying to write them again: a file that cannot be
verified must not steer a controller.
"""

from __future__ import annotations

from pathlib import Path

from symctl.files import read_head

FORMAT_VERSION = 3

USERBLOCK_BYTES = 512
IMAGE_MAGIC = b"symctl image sha256 "
"""A file's first `USERBLOCK_BYTES` (an HDF5 user block, which HDF5 skips) hold
IMAGE_MAGIC, the hex SHA-256 of every byte after the block and a newline, then zeros. The
reader checks them before the HDF5 library parses anything, so a damaged file never
reaches it: some damaged attribute headers make HDF5 (1.14.6 and 2.0.0 both) loop forever.
A file without them, written by an earlier symctl or elsewhere, is parsed as before."""

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
"""The first bytes of an HDF5 file without a user block."""


def hdf5_head(path: str | Path) -> bool | None:
    """Whether `path` begins as an HDF5 file does, or as a symctl one (`IMAGE_MAGIC`); None
    if it cannot be read (a FIFO, a directory, a missing file)."""
    head = read_head(path, max(len(HDF5_SIGNATURE), len(IMAGE_MAGIC)))
    if head is None:
        return None
    return head.startswith((HDF5_SIGNATURE, IMAGE_MAGIC))

KIND_ABSTRACTION = "abstraction"
KIND_CONTROLLER = "controller"

A_FORMAT = "format_version"
A_KIND = "kind"
A_VERSION = "symctl_version"
A_PROBLEM_NAME = "problem_name"
A_PROBLEM_FILE = "problem_file"
A_PROBLEM_TEXT = "problem_text"
A_OVERRIDE_CELLS = "override_cells"
A_OVERRIDE_VALUES = "override_values"

G_STATES = "states"
G_INPUTS = "inputs"
G_DECOMPOSITIONS = "decompositions"

D_NAMES = "names"
D_LO = "lo"
D_HI = "hi"
D_CELLS = "cells"
D_BOUNDARIES = "boundaries"
D_BOUNDARY_OFFSETS = "boundary_offsets"
D_VALUES = "values"
D_GRID = "grid"
D_GRID_OFFSETS = "grid_offsets"

A_DOMAIN = "domain"
A_CELLS_TOTAL = "cells_total"
A_N_SUBSYSTEMS = "n_subsystems"

A_LABEL = "label"
A_DOMAIN_SIZE = "domain_size"
A_SWEEPS = "sweeps"
A_STEPS = "steps"
D_MODELED = "modeled"
D_CONTROLLED = "controlled"
D_SUB_INPUTS = "inputs"
D_SHAPE = "shape"
D_INPUT_SHAPE = "input_shape"
D_SUCC_LO = "succ_lo"
D_SUCC_HI = "succ_hi"
D_OUT = "out"
D_ALLOWED_BITS = "allowed_bits"
D_DOMAIN = "domain"
D_VALUE = "value"
D_AFTER = "after"


def subsystem_key(k: int) -> str:
    """Group name of the k-th subsystem of a decomposition."""
    return f"{k:03d}"
