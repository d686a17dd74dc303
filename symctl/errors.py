"""Every error a user can cause, in one place (the CLI maps each to exit code 2).

A `ProblemError` names the file, the field (a dotted path such as
``decompositions.overlapping[2].observed``), what is wrong and what to do.
`BadInput` is a wrong argument (a state vector, a name, an option value),
`FormatError` a file that is not a readable symctl file, `ResourceError` a run
that cannot fit in memory.  The CLI renders them; nothing else in the package prints.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Issue:
    """One thing wrong with a problem file."""

    field: str
    message: str
    fix: str = ""

    def render(self) -> str:
        text = f"{self.field}: {self.message}" if self.field else self.message
        return f"{text} ({self.fix})" if self.fix else text


@dataclass
class ProblemError(Exception):
    """A problem file is malformed; carries every issue found (at least one)."""

    file: str
    issues: list[Issue] = field(default_factory=list)

    def __post_init__(self) -> None:
        super().__init__(str(self))

    def __reduce__(self) -> tuple[type[ProblemError], tuple[str, list[Issue]]]:
        """Picklable with its issues (a worker process raises it, the client reports it)."""
        return (type(self), (self.file, self.issues))

    def __str__(self) -> str:
        lines = [f"{self.file}: invalid problem file"]
        lines += [f"  - {issue.render()}" for issue in self.issues]
        return "\n".join(lines)


def problem_error(file: str, field_path: str, message: str, fix: str = "") -> ProblemError:
    """Shorthand for a single-issue error."""
    return ProblemError(file, [Issue(field_path, message, fix)])


class BadInput(ValueError):
    """A user error: wrong state vector, unknown name, no such decomposition (CLI: exit 2)."""


class FormatError(ValueError):
    """A file that is not a symctl file of a supported version."""


class ResourceError(RuntimeError):
    """A run whose memory estimate exceeds what the machine has available."""
