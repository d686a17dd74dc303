"""The README never lies: every fenced block runs, in order, in one temporary directory.

* ``sh`` blocks: each command runs in turn.  ``symctl ...`` runs in-process (typer's
  CliRunner, globs expanded as a shell would); ``make ...`` is skipped (it is what runs
  this test), after checking the target exists; anything else (``cat > f <<'EOF'`` ...)
  runs in bash with the venv's ``bin`` first on PATH.  A command must exit 0, or the
  code of a ``#> (exit N)`` line under it; every other ``#> text`` line under it must
  appear in its output (whitespace-insensitive).  Every file it says it wrote, and every
  ``-o``/``--junit``/``--json`` target, must exist.
* ``pycon`` blocks: doctests, run in the same directory after the shell blocks above them.

A block whose info string says ``slow`` (```` ```sh slow ````) runs only in the slow test,
which runs the whole README; the fast one runs every other block.
"""

from __future__ import annotations

import doctest
import glob
import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from typer.testing import CliRunner

from symctl.cli.app import app

from conftest import ROOT

README = ROOT / "README.md"
FENCE = re.compile(r"^```(\w+)([^\n]*)\n(.*?)^```", re.S | re.M)
OUTPUT_OPTIONS = ("-o", "--output", "--junit", "--json")


@dataclass
class Command:
    text: str
    expect: list[str] = field(default_factory=list)
    exit_code: int = 0


@dataclass
class Block:
    kind: str         # "sh" or "pycon"
    slow: bool
    body: str
    line: int

    def commands(self) -> list[Command]:
        """The commands of a shell block, with their `#>` expectations (heredocs kept whole)."""
        out: list[Command] = []
        lines = self.body.splitlines()
        k = 0
        while k < len(lines):
            line = lines[k].rstrip()
            k += 1
            if line.startswith("#>"):
                text = line[2:].strip()
                found = re.fullmatch(r"\(exit (\d+)\)", text)
                if found:
                    out[-1].exit_code = int(found.group(1))
                else:
                    out[-1].expect.append(text)
                continue
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            heredoc = re.search(r"<<-?'?(\w+)'?", line)
            if heredoc:
                end = heredoc.group(1)
                body = [line]
                while k < len(lines) and lines[k].strip() != end:
                    body.append(lines[k])
                    k += 1
                body.append(end)
                k += 1
                line = "\n".join(body)
            out.append(Command(line))
        return out


def readme_blocks() -> list[Block]:
    text = README.read_text(encoding="utf-8")
    blocks = []
    for m in FENCE.finditer(text):
        kind, info, body = m.group(1), m.group(2), m.group(3)
        if kind in ("sh", "pycon"):
            blocks.append(Block(kind, "slow" in info.split(), body,
                                text.count("\n", 0, m.start()) + 1))
    return blocks


def _normal(text: str) -> str:
    return " ".join(text.split())


def _argv(command: str) -> list[str]:
    """shlex words, globs expanded as a shell would (relative to the working directory)."""
    words = shlex.split(command, comments=True)
    out = []
    for w in words:
        hits = sorted(glob.glob(w)) if any(c in w for c in "*?[") else []
        out += hits or [w]
    return out


def _makefile_targets() -> set[str]:
    text = (ROOT / "Makefile").read_text()
    return set(re.findall(r"^([\w-]+):", text, re.M))


def _run_shell(cmd: Command, where: str) -> None:
    argv = _argv(cmd.text) if "\n" not in cmd.text else []
    if argv and argv[0] == "make":
        assert set(argv[1:]) <= _makefile_targets(), (where, cmd.text)
        return
    if argv and argv[0] == "symctl" and argv.count(">") <= 1:
        words, redirect = (argv[:argv.index(">")], argv[argv.index(">") + 1]) if ">" in argv \
            else (argv, None)
        result = CliRunner().invoke(app, words[1:])
        output = result.output
        code = result.exit_code
        assert "Traceback" not in output, (where, output)
        if redirect is not None:  # `symctl ... > file`: stdout goes to the file
            Path(redirect).write_text(result.stdout, encoding="utf-8")
    else:
        env = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}")
        done = subprocess.run(["bash", "-c", cmd.text], capture_output=True, text=True,
                              env=env, timeout=300, check=False)
        output, code = done.stdout + done.stderr, done.returncode
    assert code == cmd.exit_code, (where, cmd.text, code, output)
    for text in cmd.expect:
        assert _normal(text) in _normal(output), (where, cmd.text, text, output)
    if argv:
        _check_outputs(argv, output, where)


def _check_outputs(argv: list[str], output: str, where: str) -> None:
    """Every output the command was given, and every file it says it wrote, exists."""
    targets = [argv[k + 1] for k, w in enumerate(argv[:-1]) if w in OUTPUT_OPTIONS]
    if ">" in argv:
        targets.append(argv[argv.index(">") + 1])
    for line in output.splitlines():
        found = re.match(r"wrote (?:[\w -]+ )?(\S+\.\w+)", line.strip())
        if found:
            targets.append(found.group(1).rstrip(";,"))
    for t in targets:
        if t != "-":
            assert Path(t).exists(), (where, argv, t, output)


def _run_doctest(block: Block, where: str, globs: dict[str, object]) -> None:
    parser = doctest.DocTestParser()
    test = parser.get_doctest(block.body, globs, where, str(README), block.line)
    runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE)
    report: list[str] = []
    runner.run(test, out=report.append, clear_globs=False)
    globs.update(test.globs)  # later blocks see the names of earlier ones (a DocTest copies)
    assert runner.failures == 0, "".join(report)


def _workdir(tmp_path: Path) -> Path:
    shutil.copytree(ROOT / "problems", tmp_path / "problems")
    return tmp_path


def _run_readme(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, *, slow: bool) -> int:
    monkeypatch.chdir(_workdir(tmp_path))
    monkeypatch.delenv("SYMCTL_DEBUG", raising=False)
    globs: dict[str, object] = {}
    ran = 0
    for block in readme_blocks():
        if block.slow and not slow:
            continue
        where = f"README.md:{block.line}"
        if block.kind == "pycon":
            _run_doctest(block, where, globs)
            ran += 1
            continue
        for cmd in block.commands():
            _run_shell(cmd, where)
            ran += 1
    return ran


def test_readme_runs_in_order(tmp_path, monkeypatch):
    """Every block not marked slow, in order (the walk-through, the library doctests)."""
    assert _run_readme(tmp_path, monkeypatch, slow=False) > 30


@pytest.mark.slow
def test_whole_readme_runs_in_order(tmp_path, monkeypatch):
    _run_readme(tmp_path, monkeypatch, slow=True)


def test_every_shell_command_is_understood():
    """No fenced command is skipped silently: each one is symctl, make or a shell line, and
    `#>` lines follow a command."""
    blocks = readme_blocks()
    assert any(b.kind == "pycon" for b in blocks)
    for block in blocks:
        if block.kind != "sh":
            continue
        for cmd in block.commands():
            first = cmd.text.split()[0]
            assert first in ("symctl", "make", "cat"), (block.line, cmd.text)


def test_the_readme_block_parser():
    block = Block("sh", False, "# a comment\nsymctl check x.yaml   # trailing\n#> some text\n"
                  "#> (exit 2)\ncat > f.py <<'EOF'\nprint(1)\nEOF\nmake demo\n", 1)
    cmds = block.commands()
    assert [c.text for c in cmds] == ["symctl check x.yaml   # trailing",
                                      "cat > f.py <<'EOF'\nprint(1)\nEOF", "make demo"]
    assert cmds[0].expect == ["some text"] and cmds[0].exit_code == 2
    assert _argv(cmds[0].text) == ["symctl", "check", "x.yaml"]
