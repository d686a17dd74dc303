"""`symctl export`: the C99 export compiles with the system C compiler and agrees with the
Python API state by state (H, eq. 9, the first policy); the JSON export holds the same tables.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import pytest
from typer.testing import CliRunner

from symctl.app.jobs import synthesize_job
from symctl.cli.app import app
from symctl.use.controller import load_controller

from conftest import PROBLEMS, RING3

runner = CliRunner()
CC = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O1"]

DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "NAME.h"

/* stdin: lines "X v_0 ... v_{n-1}" (C99 hex floats) or "V s local"; stdout: what the API says */
int main(void)
{
    char word[8];
    static int64_t flat[4096];
    while (scanf("%7s", word) == 1) {
        if (strcmp(word, "V") == 0) {
            int s, local, j;
            double u[PFX_N_INPUTS];
            if (scanf("%d %d", &s, &local) != 2) return 2;
            for (j = 0; j < PFX_N_INPUTS; ++j) u[j] = -1.0;
            NAME_input_value(s, local, u);
            printf("V");
            for (j = 0; j < PFX_N_INPUTS; ++j) printf(" %a", u[j]);
            printf("\n");
        } else {
            double x[PFX_N_STATES], u[PFX_N_INPUTS];
            int32_t cell[PFX_N_STATES], idx[PFX_INDEX_BUFFER], count[PFX_N_SUBSYSTEMS];
            char buf[64];
            int i, s, k, in, st, fst;
            int64_t total, m;
            for (i = 0; i < PFX_N_STATES; ++i) {
                if (scanf("%63s", buf) != 1) return 2;
                x[i] = strtod(buf, NULL);
            }
            in = NAME_cell_of(x, cell);
            printf("C %d", in);
            for (i = 0; in && i < PFX_N_STATES; ++i) printf(" %d", (int)cell[i]);
            st = NAME_inputs(x, idx, count);
            printf("\nS %d", st);
            for (s = 0; s < PFX_N_SUBSYSTEMS; ++s) {
                printf(" |");
                for (k = 0; k < count[s]; ++k) printf(" %d", (int)idx[NAME_index_offset[s] + k]);
            }
            fst = NAME_first_input(x, u);
            printf("\nF %d", fst);
            for (i = 0; fst == 1 && i < PFX_N_INPUTS; ++i) printf(" %a", u[i]);
            total = NAME_inputs_flat(x, flat, 4096);
            printf("\nL %lld", (long long)total);
            for (m = 0; m < total && m < 4096; ++m) printf(" %lld", (long long)flat[m]);
#ifdef PFX_HAS_VALUE
            printf("\nW %d\n", (int)NAME_value(x));
#else
            printf("\nW none\n");
#endif
        }
    }
    return 0;
}
"""


def run(*args):
    result = runner.invoke(app, [str(a) for a in args])
    assert "Traceback" not in result.output, result.output
    return result


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("export")
    case1 = root / "case1.ctl.h5"
    synthesize_job(PROBLEMS / "paper_case1.yaml", None, case1)
    (root / "ring3.yaml").write_text(RING3)
    ring3 = root / "ring3.ctl.h5"
    synthesize_job(root / "ring3.yaml", None, ring3)
    toy = root / "toy.ctl.h5"
    synthesize_job(PROBLEMS / "toy_reach_avoid.yaml", None, toy)
    return {"case1": case1, "ring3": ring3, "toy": toy}


def _states(ctl, rng, n=300):
    p = ctl.problem
    xs = [p.x_lo + rng.random((n, p.n_states)) * (p.x_hi - p.x_lo),          # inside X
          p.x_lo - 0.5 + rng.random((n // 3, p.n_states)) * (p.x_hi - p.x_lo + 1)]  # some out
    if ctl.domain_size():
        xs.append(ctl.sample(n, rng))
    edges = []                                     # points on cell boundaries: the H rule
    for _ in range(n // 3):
        x = p.x_lo + rng.random(p.n_states) * (p.x_hi - p.x_lo)
        i = int(rng.integers(p.n_states))
        x[i] = p.boundaries[i][int(rng.integers(len(p.boundaries[i])))]
        edges.append(x)
    xs.append(np.array(edges))
    nan = np.full((1, p.n_states), 20.0)
    nan[0, 0] = np.nan
    xs.append(nan)
    return np.concatenate(xs)


def _build(tmp_path, ctl_file, decomposition, name="symctl", *extra):
    out = tmp_path / "c"
    r = run("export", ctl_file, "-d", decomposition, "--format", "c", "-o", out, "--name", name,
            *extra)
    assert r.exit_code == 0, r.output
    assert f"wrote {out / (name + '.c')}" in r.stdout
    driver = out / "driver.c"
    driver.write_text(DRIVER.replace("NAME", name).replace("PFX", name.upper()))
    exe = tmp_path / "driver"
    proc = subprocess.run([CC, *CFLAGS, "-I", str(out), str(out / f"{name}.c"), str(driver),
                           "-o", str(exe)], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    return exe


@pytest.mark.skipif(CC is None, reason="no C compiler")
@pytest.mark.parametrize("which, decomposition", [("case1", "overlapping"),
                                                  pytest.param("case1", "centralized",
                                                               marks=pytest.mark.slow),
                                                  ("case1", "local"),
                                                  ("ring3", "pairs"),
                                                  ("ring3", "centralized"),
                                                  ("toy", "centralized"),
                                                  ("toy", "overlapping")])
def test_c_export_agrees_with_python(files, tmp_path, which, decomposition):
    ctl = load_controller(files[which], decomposition)
    force = () if ctl.domain_size() else ("--force",)   # an empty domain is exported on demand
    exe = _build(tmp_path, files[which], decomposition, "ctl_" + which, *force)
    rng = np.random.default_rng(8)
    xs = _states(ctl, rng)
    text = "".join("X " + " ".join(float(v).hex() for v in x) + "\n" for x in xs)
    proc = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    lines = proc.stdout.splitlines()
    assert len(lines) == 5 * len(xs)
    p = ctl.problem
    strides = [int(np.prod(p.values[j + 1:])) for j in range(len(p.values))]
    n_in_domain = n_in_target = 0
    for k, x in enumerate(xs):
        c_line, s_line, f_line, l_line, w_line = lines[5 * k: 5 * k + 5]
        cell = ctl.cell_of(x)
        assert c_line.split() == ["C", "0"] if cell is None else \
            c_line.split() == ["C", "1", *map(str, cell)], (x, c_line)
        s = ctl.inputs(x)
        status, *groups = s_line[2:].split(" |")
        want_status = -1 if cell is None else (1 if s else 0)
        if ctl.is_reach:   # symctl_value is the steps to go; at a target cell: IN_TARGET
            value = ctl.value(x) if cell is not None else None
            assert w_line == f"W {-1 if value is None else value}", (x, w_line)
            if cell is not None and bool(ctl.reached(np.array([x]))[0]):
                want_status, n_in_target = 2, n_in_target + 1
        else:
            assert w_line == "W none"
        assert int(status) == want_status, (x, s_line)
        if cell is not None:   # per subsystem: the allowed local indices at H(x)
            for t, g in zip(ctl.subsystems, groups, strict=True):
                local = int(t.flat_cells(np.array([cell]))[0])
                assert [int(v) for v in g.split()] == np.flatnonzero(t.allowed[local]).tolist()
        f = f_line.split()
        assert int(f[1]) == want_status
        if s:
            n_in_domain += 1
            assert [float.fromhex(v) for v in f[2:]] == s.first().tolist()
            flat = [sum(d * st for d, st in zip(idx, strides, strict=True)) for idx in s.indices()]
            got = [int(v) for v in l_line.split()[1:]]
            assert int(l_line.split()[1]) == s.count
            assert got[1:] == flat[:4096]           # same order as InputSet.indices()
        else:
            assert l_line.split() == ["L", "0"]
    if ctl.domain_size():
        assert n_in_domain > 100
    if ctl.is_reach and not ctl.stays:
        assert n_in_target > 0
    # input_value: every local input of every subsystem decodes to the Python values
    queries = [(s, v) for s, t in enumerate(ctl.subsystems) for v in range(t.n_inputs)]
    proc = subprocess.run([str(exe)], input="".join(f"V {s} {v}\n" for s, v in queries),
                          capture_output=True, text=True, check=True)
    for (s, v), line in zip(queries, proc.stdout.splitlines(), strict=True):
        t = ctl.subsystems[s]
        u = [float.fromhex(w) for w in line.split()[1:]]
        for m, j in enumerate(t.inputs):
            assert u[j] == t.values[v, m]
        assert all(u[j] == -1.0 for j in range(ctl.n_inputs) if j not in t.inputs)


@pytest.mark.skipif(CC is None, reason="no C compiler")
def test_c_export_is_documented_and_self_contained(files, tmp_path):
    _build(tmp_path, files["case1"], "overlapping")
    header = (tmp_path / "c" / "symctl.h").read_text()
    for needle in ("int symctl_inputs(const double *x, int32_t *idx, int32_t *count);",
                   "int symctl_cell_of(const double *x, int32_t *cell);",
                   "int symctl_first_input(const double *x, double *u);",
                   "#define SYMCTL_N_STATES 4", "#define SYMCTL_INDEX_BUFFER 16",
                   "lower index", "states: T1, T2, T3, T4"):
        assert needle in header, needle
    source = (tmp_path / "c" / "symctl.c").read_text()
    assert "#include <math.h>" not in source and "malloc" not in source


def test_json_export_holds_the_same_tables(files, tmp_path):
    r = run("export", files["case1"], "-d", "overlapping", "--format", "json", "-o", tmp_path)
    assert r.exit_code == 0, r.output
    data = json.loads((tmp_path / "symctl.json").read_text())
    ctl = load_controller(files["case1"], "overlapping")
    assert data["format"] == "symctl-controller-tables" and data["domain"] == "8710"
    assert [s["name"] for s in data["states"]] == ctl.state_names
    for s, b in zip(data["states"], ctl.problem.boundaries, strict=True):
        assert s["boundaries"] == b.tolist()
    for u, v in zip(data["inputs"], ctl.problem.input_grid, strict=True):
        assert u["values"] == v.tolist()
    for js, t in zip(data["subsystems"], ctl.subsystems, strict=True):
        assert js["modeled"] == list(t.modeled) and js["inputs"] == list(t.inputs)
        assert js["shape"] == list(t.shape) and js["domain_size"] == t.domain_size
        raw = np.frombuffer(bytes.fromhex(js["allowed_bits_hex"]), dtype=np.uint8)
        bits = np.unpackbits(raw.reshape(-1, js["row_bytes"]), axis=1, count=t.n_inputs)
        assert np.array_equal(bits.astype(bool), t.allowed)


def test_export_errors(files, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    for args, msg in ((["--format", "rust"], "--format 'rust'"),
                      (["--name", "9lives"], "must be a C identifier"),
                      (["-o", blocker], "is not a directory"),
                      (["-d", "nosuch"], "no decomposition 'nosuch'")):
        r = run("export", files["case1"], *args)
        assert r.exit_code == 2, (args, r.output)
        assert msg in r.output, (args, r.output)


def test_help_has_an_example():
    r = run("export", "--help")
    assert r.exit_code == 0 and "Example:" in r.stdout


def test_reach_exports_carry_the_value_tables(files, tmp_path):
    r = run("export", files["toy"], "-d", "centralized", "--format", "json", "-o", tmp_path)
    assert r.exit_code == 0, r.output
    data = json.loads((tmp_path / "symctl.json").read_text())
    ctl = load_controller(files["toy"], "centralized")
    assert data["specification"] == "reach_avoid" and "value_rule" in data
    for js, t in zip(data["subsystems"], ctl.subsystems, strict=True):
        assert js["value"] == t.value.tolist()
    r = run("export", files["toy"], "-d", "centralized", "--format", "c", "-o", tmp_path / "c")
    assert r.exit_code == 0, r.output
    header = (tmp_path / "c" / "symctl.h").read_text()
    for needle in ("int32_t symctl_value(const double *x);", "#define SYMCTL_HAS_VALUE 1",
                   "#define SYMCTL_IN_TARGET 2", "forces the target within symctl_value(x)"):
        assert needle in header, needle
    source = (tmp_path / "c" / "symctl.c").read_text()
    assert "static const int8_t value_0[64]" in source   # the narrowest type: values <= 5
    r = run("export", files["toy"], "-d", "overlapping", "--format", "c", "-o", tmp_path / "o")
    header = (tmp_path / "o" / "symctl.h").read_text()
    assert "SYMCTL_IN_TARGET" not in header and "and keeps it there" in header


# --- hardening: nothing from the problem reaches the C text unescaped ----------------------

EVIL_NAME = 'evil */ int injected = 1; /* ??/ "quote" \\ back'


@pytest.fixture(scope="module")
def evil(tmp_path_factory):
    """ring3 with a problem name and a decomposition name that try to end the comment."""
    root = tmp_path_factory.mktemp("evil")
    text = RING3.replace("name: ring3", f"name: '{EVIL_NAME}'").replace(
        "  centralized:", '  "*?? end \\" ??= * int also_injected;":')
    (root / "evil.yaml").write_text(text)
    ctl = root / "evil.ctl.h5"
    synthesize_job(root / "evil.yaml", None, ctl)
    return ctl


@pytest.mark.skipif(CC is None, reason="no C compiler")
def test_names_cannot_inject_code(evil, tmp_path):
    out = tmp_path / "c"
    dec = '*?? end " ??= * int also_injected;'
    r = run("export", evil, "-d", dec, "-o", out)
    assert r.exit_code == 0, r.output
    for name in ("symctl.c", "symctl.h"):
        proc = subprocess.run([CC, "-std=c99", "-E", "-P", "-I", str(out), str(out / name)],
                              capture_output=True, text=True, check=True)
        assert "injected" not in proc.stdout            # only ever inside a comment
    assert "evil * / int injected" in (out / "symctl.c").read_text()
    proc = subprocess.run([CC, *CFLAGS, "-c", str(out / "symctl.c"), "-o", str(tmp_path / "x.o")],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr


def test_c_strings_and_comments_are_escaped():
    from symctl.use.export import c_comment, c_string

    assert c_comment("a */ b /* c ??/ d\n\x1b é") == "a * / b / * c ? ?/ d? ? ?"
    assert "*/" not in c_comment("*/*/*/") and "??" not in c_comment("????")
    assert c_string('say "hi" \\ ??= é') == '"say \\"hi\\" \\\\ \\?\\?= \\303\\251"'


@pytest.mark.skipif(CC is None, reason="no C compiler")
def test_a_header_of_another_export_does_not_compile(files, tmp_path):
    """An old symctl.c beside a new symctl.h compiled before and consulted the wrong tables:
    now the fingerprints differ and #error stops the build."""
    a, b = tmp_path / "a", tmp_path / "b"
    assert run("export", files["case1"], "-d", "overlapping", "-o", a).exit_code == 0
    assert run("export", files["case1"], "-d", "centralized", "-o", b).exit_code == 0
    fa = re.search(r"#define SYMCTL_FINGERPRINT 0x([0-9a-f]{15})\n", (a / "symctl.h").read_text())
    assert fa and f'symctl_fingerprint[] = "{fa.group(1)}"' in (a / "symctl.c").read_text()
    shutil.copy(b / "symctl.h", a / "symctl.h")
    proc = subprocess.run([CC, *CFLAGS, "-c", str(a / "symctl.c"), "-I", str(a), "-o",
                           str(tmp_path / "x.o")], capture_output=True, text=True, check=False)
    assert proc.returncode != 0
    assert "fingerprints differ" in proc.stderr


def test_an_empty_domain_needs_force(files, tmp_path):
    ctl = load_controller(files["case1"], "local")
    assert ctl.domain_size() == 0
    r = run("export", files["case1"], "-d", "local", "-o", tmp_path / "c")
    assert r.exit_code == 2 and "dom C_c of 'local' is empty" in r.output and "--force" in r.output
    assert not (tmp_path / "c").exists()
    r = run("export", files["case1"], "-d", "local", "-o", tmp_path / "c", "--force")
    assert r.exit_code == 0, r.output


def test_a_controller_without_subsystems_is_refused(files, tmp_path):
    from symctl.errors import BadInput
    from symctl.use.controller import Controller
    from symctl.use.export import export

    ctl = load_controller(files["case1"], "overlapping")
    empty = Controller(ctl.problem, "overlapping", [], ctl.path)
    with pytest.raises(BadInput, match="has no subsystem"):
        export(empty, "c", tmp_path / "c", force=True)
    assert not (tmp_path / "c").exists()
