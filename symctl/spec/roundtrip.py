"""Write a copy of a problem file with decompositions added, keeping the user's file.

The copy is made with ruamel.yaml's round-trip mode, which keeps comments, key order and
flow styles (PyYAML drops comments).  The new decompositions go at the end of
``decompositions:``, each after a comment saying where it came from.  Subsystems that
are one index family up to a shift (room i controlled, rooms i-1 and i+1 observed, input
u[i]) are written as one ``for:`` entry, as a user would (`family_entries`); every copy is
read back through `load_problem_text` and must give exactly the subsystems asked for.
"""

from __future__ import annotations

import io
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap, CommentedSeq
from ruamel.yaml.error import YAMLError
from ruamel.yaml.scalarstring import DoubleQuotedScalarString

from symctl.errors import problem_error
from symctl.files import write_text
from symctl.spec.expand import FlatProblem, load_problem_text
from symctl.spec.names import Family, NameError_, OutOfRange, resolve_name_string, split_family


@dataclass(frozen=True)
class Named:
    """One subsystem by name: I^c, I^o and J as the problem file spells them."""

    controlled: tuple[str, ...]
    observed: tuple[str, ...]
    inputs: tuple[str, ...]

    def key(self) -> tuple[frozenset[str], frozenset[str], frozenset[str]]:
        return frozenset(self.controlled), frozenset(self.observed), frozenset(self.inputs)


Entry = dict[str, Any]
"""One item of a decomposition's list, as written: controlled/observed/inputs, maybe for."""

_INDENTS = ((2, 4, 2), (2, 2, 0), (4, 6, 2), (4, 4, 0), (2, 4, 0))
"""(mapping, sequence, dash offset) indentations tried, to reproduce the file unchanged."""


# --- index families --------------------------------------------------------------------------

def _member(name: str, families: Mapping[str, Family]) -> tuple[Family, int] | None:
    parts = split_family(name)
    if parts is None or not parts[1].isdigit() or parts[0] not in families:
        return None
    return families[parts[0]], int(parts[1])


def _relative(name: str, index: str, k: int,
              families: Mapping[str, Family]) -> tuple[tuple[int, str, int], str]:
    """`name` written relative to member k of index `index` (T[5] at k = 4 is ``T[i+1]``),
    with a sort key that puts a template's names in one order whatever k is."""
    found = _member(name, families)
    if found is None or found[0].index != index:
        return (1, name, 0), name
    fam, m = found
    offset = m - k
    if fam.wrap:  # the shortest way round the ring
        offset = (offset + fam.size // 2) % fam.size - fam.size // 2
    text = f"{fam.base}[{index}]" if offset == 0 else f"{fam.base}[{index}{offset:+d}]"
    return (0, fam.base, offset), text


def _template(sub: Named, families: Mapping[str, Family]) -> tuple[str, int, Named] | None:
    """(index, k, the subsystem relative to member k of its first controlled state)."""
    found = _member(sub.controlled[0], families)
    if found is None:
        return None
    index, k = found[0].index, found[1]
    rel = [tuple(text for _, text in sorted(_relative(n, index, k, families) for n in names))
           for names in (sub.controlled, sub.observed, sub.inputs)]
    return index, k, Named(*rel)


def _expand(template: Named, binding: dict[str, int],
            families: Mapping[str, Family]) -> Named | None:
    """What `symctl.spec.expand` makes of a ``for:`` entry at one binding (observed names
    past a line's end dropped), or None where it would refuse it."""
    out = []
    for names, drop in ((template.controlled, False), (template.observed, True),
                        (template.inputs, False)):
        got: list[str] = []
        for text in names:
            try:
                got.append(resolve_name_string(text, binding, families))
            except OutOfRange:
                if not drop:
                    return None
            except NameError_:
                return None
        if len(set(got)) != len(got):
            return None
        out.append(tuple(got))
    named = Named(*out)
    return None if set(named.controlled) & set(named.observed) else named


def family_entries(subs: Sequence[Named], families: Mapping[str, Family]) -> list[Entry]:
    """The entries of one decomposition: a ``for:`` entry for each run of subsystems that
    is one template shifted along an index (checked by expanding it), the rest explicit."""
    templates = {n: _template(s, families) for n, s in enumerate(subs)}
    by_ref: dict[tuple[str, int], list[int]] = {}
    for n, t in templates.items():
        if t is not None:
            by_ref.setdefault((t[0], t[1]), []).append(n)
    counts = Counter((t[0], t[2]) for t in templates.values() if t is not None)
    sizes = {f.index: f.size for f in families.values()}
    used: set[int] = set()
    placed: dict[int, Entry] = {}
    for (index, tmpl), _ in counts.most_common():
        match = _match(tmpl, index, sizes[index], subs, by_ref, used, families)
        if match is not None:
            used.update(match)
            placed[min(match)] = _entry(tmpl, index)
    for n, sub in enumerate(subs):
        if n not in used:
            placed[n] = _entry(sub, None)
    return [placed[n] for n in sorted(placed)]


def _match(tmpl: Named, index: str, size: int, subs: Sequence[Named],
           by_ref: dict[tuple[str, int], list[int]], used: set[int],
           families: Mapping[str, Family]) -> list[int] | None:
    """The subsystems the template gives for index = 1..size, one each, or None."""
    chosen = []
    for k in range(1, size + 1):
        want = _expand(tmpl, {index: k}, families)
        if want is None:
            return None
        hit = next((n for n in by_ref.get((index, k), []) if n not in used and n not in chosen
                    and subs[n].key() == want.key()), None)
        if hit is None:
            return None
        chosen.append(hit)
    return chosen


def _entry(sub: Named, index: str | None) -> Entry:
    entry: Entry = {} if index is None else {"for": index}
    entry["controlled"] = list(sub.controlled)
    if sub.observed:
        entry["observed"] = list(sub.observed)
    entry["inputs"] = list(sub.inputs)
    return entry


# --- the round trip --------------------------------------------------------------------------

def _yaml(indent: tuple[int, int, int]) -> YAML:
    y = YAML(typ="rt")
    y.preserve_quotes = True
    y.width = 4096
    y.indent(mapping=indent[0], sequence=indent[1], offset=indent[2])
    return y


def _dump(y: YAML, data: Any) -> str:
    buf = io.StringIO()
    y.dump(data, buf)
    return buf.getvalue()


def _load(flat: FlatProblem) -> tuple[YAML, Any]:
    """The file as a round-trip document, with the indentation that reproduces it."""
    for indent in _INDENTS:
        y = _yaml(indent)
        try:
            doc = y.load(flat.text)
        except YAMLError as exc:  # pragma: no cover - the file was parsed by PyYAML already
            raise problem_error(flat.file, "", f"cannot be re-read for writing: {exc}",
                                "fix the YAML syntax") from None
        if _dump(y, doc) == flat.text:
            return y, doc
    return _yaml(_INDENTS[0]), doc


def _flow(entry: Entry) -> CommentedMap:
    item = CommentedMap()
    for key, value in entry.items():
        if isinstance(value, list):
            seq = CommentedSeq([DoubleQuotedScalarString(v) if "[" in v else v for v in value])
            seq.fa.set_flow_style()
            item[key] = seq
        else:
            item[key] = value
    item.fa.set_flow_style()
    return item


def with_decompositions(flat: FlatProblem, new: Mapping[str, Sequence[Named]],
                        notes: Mapping[str, str]) -> str:
    """The text of `flat`'s file with the decompositions `new` added (index families as
    ``for:`` entries where they fit), each after the comment ``notes[name]``.  Read back,
    it gives exactly `new` (an AssertionError otherwise: a bug, not a user's error)."""
    y, doc = _load(flat)
    decomps = doc["decompositions"]
    for name, subs in new.items():
        assert name not in decomps, name
        seq = CommentedSeq([_flow(e) for e in family_entries(subs, flat.families)])
        decomps[name] = seq
        if notes.get(name) and not decomps.fa.flow_style():
            decomps.yaml_set_comment_before_after_key(name, before=notes[name],
                                                      indent=_key_indent(flat.text))
    text = _dump(y, doc)
    back = load_problem_text(text, flat.file)
    for name, subs in new.items():
        got = Counter(Named(s.controlled, s.observed, s.inputs).key()
                      for s in back.decompositions[name])
        assert got == Counter(s.key() for s in subs), f"{name} does not read back as written"
    return text


def _key_indent(text: str) -> int:
    """Column of the keys under ``decompositions:`` (2 if it cannot be seen)."""
    lines = text.splitlines()
    for n, line in enumerate(lines):
        if line.startswith("decompositions:"):
            for nxt in lines[n + 1:]:
                if nxt.strip() and not nxt.lstrip().startswith("#"):
                    return len(nxt) - len(nxt.lstrip())
    return 2


def write_problem_text(path: str | Path, text: str) -> None:
    """Write a problem file's text (atomically, see `symctl.files`)."""
    write_text(path, text)
