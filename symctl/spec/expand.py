"""Validate a problem mapping and expand its index families into a flat problem.

`load_problem` is the single entry of the spec layer: YAML text in, a
`FlatProblem` (every state, input, dynamics row and subsystem spelled out) or
a `ProblemError` out.  Rules checked here are the paper's Section 3.1: the
controlled sets I^c_sigma partition I, the input sets J_sigma partition J,
I^o_sigma is disjoint from I^c_sigma.  What an expression may contain (and so which
names are taken by functions) is the model's business: `symctl.model.problem`.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from itertools import chain, combinations, pairwise
from operator import eq
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from pydantic import ValidationError

from symctl.collect import paused_collection
from symctl.errors import Issue, ProblemError
from symctl.spec.models import (
    MAX_COUNT,
    MAX_GRID_VALUES,
    MAX_MEMBERS,
    MAX_SUBSYSTEMS,
    MIN_CELL_ULPS,
    ExpectSpec,
    ProblemSpec,
    SubsystemSpec,
    default_rounding,
)
from symctl.spec.names import (
    Family,
    NameError_,
    OutOfRange,
    member_names,
    resolve_name_string,
    split_family,
)
from symctl.spec.specification import FlatSpecification, expand_specification
from symctl.spec.strings import string_issues
from symctl.spec.validation import render_validation_error
from symctl.spec.yamlload import dump_yaml_text, load_yaml_file, load_yaml_text


@dataclass(frozen=True)
class FlatComponent:
    """A state (cells), input (values or explicit points) or disturbance after expansion.

    For an input with `points`, ``count`` is their number and ``lo``/``hi`` their range
    (the declared one, or the hull of the points); disturbances have ``count`` 1.
    """

    name: str
    lo: float
    hi: float
    count: int
    points: tuple[float, ...] | None = None


class FlatRow(NamedTuple):
    """One dynamics row x_i(t+1) = text, with the index binding it was expanded under.

    This and `FlatSubsystem` are named tuples, not dataclasses: a million-member family
    makes a million of each, and a tuple is made in a third of the time."""

    state: str
    text: str
    binding: dict[str, int]
    field: str


class FlatSubsystem(NamedTuple):
    """Index sets of one subsystem, by name; `field` locates it in the file."""

    controlled: tuple[str, ...]
    observed: tuple[str, ...]
    inputs: tuple[str, ...]
    field: str


@dataclass
class FlatProblem:
    """A validated problem with every family expanded."""

    file: str
    text: str
    name: str
    description: str
    constants: dict[str, float]
    states: list[FlatComponent]
    inputs: list[FlatComponent]
    rows: list[FlatRow]
    families: dict[str, Family]
    decompositions: dict[str, list[FlatSubsystem]]
    reach_method: str
    overrides: dict[str, int] = field(default_factory=dict)
    expect: dict[str, ExpectSpec] = field(default_factory=dict)  # `expect:` block, per decomposition
    disturbances: list[FlatComponent] = field(default_factory=list)
    reach_rounding: str = "outward"   # "nearest" | "outward" (default: spec.models.default_rounding)
    sampling: float | None = None     # time.sampling: dynamics are dx/dt, period tau
    substeps: int | None = None       # reach.substeps (integration steps per period)
    indices: tuple[str, ...] = ()     # names declared under `index:`
    specification: FlatSpecification = field(default_factory=FlatSpecification)


def load_problem(path: str | Path, *, cells: int | None = None,
                 values: int | None = None) -> FlatProblem:
    """Read, validate and expand a problem file (CLI overrides --cells/--values applied)."""
    data, text = load_yaml_file(path)
    return expand_problem(data, text, str(path), cells=cells, values=values)


def load_problem_text(text: str, file: str = "<string>", *, cells: int | None = None,
                      values: int | None = None) -> FlatProblem:
    """Same as `load_problem` for YAML text already in memory (tests, embedded files)."""
    return expand_problem(load_yaml_text(text, file), text, file, cells=cells, values=values)


def load_problem_data(data: Mapping[str, Any], file: str = "<dict>", *,
                      cells: int | None = None, values: int | None = None) -> FlatProblem:
    """Same as `load_problem` for a problem given as a mapping (what the YAML would parse to).

    The mapping is written out as YAML text first (`dump_yaml_text`) and that text is
    parsed, so a problem from a dict embeds, like one from a file, the text it was built
    from."""
    if not isinstance(data, Mapping):
        raise ProblemError(file, [Issue("", f"a problem is a mapping (name:, states:, ...), got "
                                        f"{type(data).__name__}", "pass a dict or a file path")])
    return load_problem_text(dump_yaml_text(data), file, cells=cells, values=values)


def expand_problem(data: Mapping[str, Any], text: str, file: str, *, cells: int | None = None,
                   values: int | None = None) -> FlatProblem:
    """Validate with pydantic, then expand families and check the cross-field rules."""
    for flag, number in (("--cells", cells), ("--values", values)):
        if number is not None and not 1 <= number <= MAX_COUNT:
            raise ProblemError(file, [Issue(flag, f"must be between 1 and {MAX_COUNT}, got "
                                            f"{number}", f"pass a whole number such as {flag} 10")])
    strings = string_issues(dict(data))
    if strings:
        raise ProblemError(file, strings)
    try:
        spec = ProblemSpec.model_validate(dict(data))
    except ValidationError as exc:
        raise ProblemError(file, render_validation_error(exc)) from None
    with paused_collection():  # `symctl.collect`: a family's members are many small objects
        return _Expander(spec, text, file).run(cells, values)


class _Expander:
    def __init__(self, spec: ProblemSpec, text: str, file: str) -> None:
        self.spec, self.text, self.file = spec, text, file
        self.issues: list[Issue] = []
        self.families: dict[str, Family] = {}

    def fail(self, field_path: str, message: str, fix: str = "") -> None:
        self.issues.append(Issue(field_path, message, fix))

    def run(self, cells: int | None, values: int | None) -> FlatProblem:
        spec = self.spec
        self._check_sizes(cells, values)
        self._raise()
        states = self._components("states", {k: (v.range, v.cells) for k, v in spec.states.items()},
                                  cells)
        inputs = self._inputs(values)
        disturbances = self._components("disturbances",
                                        {k: (v.range, 1) for k, v in spec.disturbances.items()},
                                        None)
        self._check_clashes(states, inputs, disturbances)
        self._check_time()
        self._raise()
        rows = self._rows([s.name for s in states])
        state_names = [s.name for s in states]
        input_names = [u.name for u in inputs]
        decomps = {name: self._decomposition(name, subs, state_names, input_names)
                   for name, subs in spec.decompositions.items()}
        self._raise()
        specification = expand_specification(
            spec.specification, {s.name: (s.lo, s.hi) for s in states}, self.families,
            {name: [sub.controlled + sub.observed for sub in subs]
             for name, subs in decomps.items()}, self.fail)
        self._raise()
        overrides = {k: v for k, v in (("cells", cells), ("values", values)) if v is not None}
        return FlatProblem(self.file, self.text, spec.name, spec.description, dict(spec.constants),
                           states, inputs, rows, self.families, decomps, spec.reach.method,
                           overrides, dict(spec.expect),
                           disturbances=disturbances,
                           reach_rounding=spec.reach.rounding or default_rounding(
                               spec.time is not None),
                           sampling=spec.time.sampling if spec.time is not None else None,
                           substeps=spec.reach.substeps,
                           indices=tuple(spec.index),
                           specification=specification)

    def _raise(self) -> None:
        if self.issues:
            raise ProblemError(self.file, self.issues)

    def _members(self, key: str) -> int:
        """How many components a declaration expands to (before expanding it)."""
        fam = split_family(key)
        if fam and not fam[1].isdigit():
            ispec = self.spec.index.get(fam[1])
            return 0 if ispec is None or isinstance(ispec, int) else ispec.size
        return 1

    def _check_sizes(self, cells: int | None, values: int | None) -> None:
        """Everything that expanding and building the grids would allocate, bounded before
        anything is allocated: family members, subsystems, cell boundaries and input
        values (the resource guard of the heavy steps comes later, in the pipeline)."""
        spec = self.spec
        members = sum(self._members(k) for section in (spec.states, spec.inputs,
                                                       spec.disturbances) for k in section)
        if members > MAX_MEMBERS:
            self.fail("index", f"the index families expand to {members:,} states, inputs and "
                      f"disturbances, more than {MAX_MEMBERS:,}", "use smaller index sizes")
        for dname, subs in spec.decompositions.items():
            n = sum(self.spec.index[s.for_].size if s.for_ in self.spec.index else 1
                    for s in subs)
            if n > MAX_SUBSYSTEMS:
                self.fail(f"decompositions.{dname}", f"expands to {n:,} subsystems, more than "
                          f"{MAX_SUBSYSTEMS:,}", "use smaller index sizes")
        grid = sum(self._members(k) * ((cells or v.cells) + 1) for k, v in spec.states.items())
        grid += sum(self._members(k) * (len(v.points) if v.points is not None else
                                        values or v.values or 1) for k, v in spec.inputs.items())
        if grid > MAX_GRID_VALUES:
            self.fail("states", f"the grids would hold {grid:,} cell boundaries and input values "
                      f"({grid * 8 / 2**30:,.1f} GB), more than {MAX_GRID_VALUES:,}",
                      "use fewer cells or values (--cells/--values)")
        for key, st in spec.states.items():
            self._check_width(f"states.{key}", "states", st.range, cells or st.cells)
        for key, inp in spec.inputs.items():
            if inp.range is not None:
                count = (values or inp.values) if inp.values is not None else 1
                self._check_width(f"inputs.{key}", "inputs", inp.range, count)
        for key, dist in spec.disturbances.items():
            self._check_width(f"disturbances.{key}", "disturbances", dist.range, 1)

    def _check_width(self, path: str, section: str, rng: tuple[float, float], count: int) -> None:
        """hi - lo must be a finite float, and cells (or the steps between evenly spaced
        input values) at least `MIN_CELL_ULPS` ulps wide: the boundaries lo + k*(hi-lo)/n
        are then finite and strictly increasing."""
        lo, hi = rng
        if not math.isfinite(hi - lo):
            self.fail(f"{path}.range", f"the width of [{lo:g}, {hi:g}] overflows a 64-bit "
                      "float", "use a smaller range (|hi - lo| below 1.7e308)")
            return
        parts = count if section == "states" else count - 1
        if parts < 1:
            return
        width = (hi - lo) / parts
        ulp = math.ulp(max(abs(lo), abs(hi)))
        if width < MIN_CELL_ULPS * ulp:
            what = "cells" if section == "states" else "values"
            self.fail(f"{path}.{what}", f"{count} {what} of [{lo!r}, {hi!r}] are "
                      f"{width:.3g} apart, less than {MIN_CELL_ULPS} ulps ({MIN_CELL_ULPS * ulp:.3g}) "
                      "of floating point", f"use fewer {what} or a wider range")

    def _components(self, section: str, entries: Mapping[str, tuple[tuple[float, float], int]],
                    override: int | None) -> list[FlatComponent]:
        out: list[FlatComponent] = []
        for key, ((lo, hi), declared) in entries.items():
            count = override if override is not None else declared
            fam = split_family(key)
            if fam and not fam[1].isdigit():
                base, idx = fam
                ispec = self.spec.index.get(idx)
                if ispec is None:
                    self.fail(f"{section}.{key}", f"index {idx!r} is not declared",
                              f"add `index: {{{idx}: N}}`")
                    continue
                assert not isinstance(ispec, int)
                self.families[base] = Family(base, idx, ispec.size, ispec.wrap)
                out += [FlatComponent(f"{base}[{k}]", lo, hi, count)
                        for k in range(1, ispec.size + 1)]
            else:
                out.append(FlatComponent(key, lo, hi, count))
        if len({comp.name for comp in out}) == len(out):
            return out  # no name declared twice
        seen: set[str] = set()
        for comp in out:
            if comp.name in seen:
                self.fail(section, f"{comp.name} is declared twice", "remove one declaration")
            seen.add(comp.name)
        return out

    def _inputs(self, override: int | None) -> list[FlatComponent]:
        """Inputs: `range` + `values` (linspace), or explicit `points` (range optional).

        --values overrides `values` only; an explicit list of points is kept as written."""
        entries: dict[str, tuple[tuple[float, float], int]] = {}
        points: dict[str, tuple[float, ...]] = {}
        for key, spec in self.spec.inputs.items():
            path = f"inputs.{key}"
            if (spec.values is None) == (spec.points is None):
                self.fail(path, "give exactly one of `values` (a number of evenly spaced "
                          "values) and `points` (an explicit list)",
                          "write e.g. `values: 4` or `points: [0, 1]`")
                continue
            if spec.points is not None:
                pts = tuple(float(v) for v in spec.points)
                if any(b <= a for a, b in pairwise(pts)):
                    self.fail(f"{path}.points", "points must be strictly increasing",
                              "sort the list and remove repeated values")
                    continue
                rng = spec.range if spec.range is not None else (pts[0], pts[-1])
                if spec.range is not None and not (rng[0] <= pts[0] and pts[-1] <= rng[1]):
                    self.fail(f"{path}.points", f"points {list(pts)} are not all inside the "
                              f"range [{rng[0]:g}, {rng[1]:g}]",
                              "widen the range or drop the points outside it")
                    continue
                points[key] = pts
                entries[key] = (rng, len(pts))
            elif spec.range is None:
                self.fail(f"{path}.range", "an input with `values` needs a `range`",
                          "add `range: [lo, hi]`")
            else:
                assert spec.values is not None
                entries[key] = (spec.range, spec.values if override is None else override)
        comps = self._components("inputs", entries, None)
        if not points:
            return comps
        out = []
        for comp in comps:
            base = split_family(comp.name)
            key = comp.name if comp.name in points else (
                f"{base[0]}[{self.families[base[0]].index}]" if base and base[0] in self.families
                else comp.name)
            found = points.get(key)
            out.append(comp if found is None else FlatComponent(comp.name, comp.lo, comp.hi,
                                                                comp.count, found))
        return out

    def _check_time(self) -> None:
        """`time.sampling` > 0; `reach.substeps` only for sampled systems."""
        t, reach = self.spec.time, self.spec.reach
        if t is not None and not t.sampling > 0:
            self.fail("time.sampling", f"the sampling period must be > 0, got {t.sampling:g}",
                      "write a positive period such as `sampling: 0.5`")
        if t is None and reach.substeps is not None:
            self.fail("reach.substeps", "substeps only apply to sampled continuous-time "
                      "systems (`time: {sampling: ...}`)", "remove `substeps` or add a `time:` "
                      "block")

    def _check_clashes(self, states: list[FlatComponent], inputs: list[FlatComponent],
                       disturbances: list[FlatComponent] | None = None) -> None:
        """No name in two groups (names taken by functions: `symctl.model.problem`)."""
        groups = {"states": {s.name for s in states}, "inputs": {u.name for u in inputs},
                  "disturbances": {w.name for w in disturbances or []},
                  "constants": set(self.spec.constants), "index": set(self.spec.index)}
        for fam in self.families:
            groups.setdefault("families", set()).add(fam)
        named = list(groups.values())
        if all(a.isdisjoint(b) for k, a in enumerate(named) for b in named[k + 1:]):
            return  # set operations in C: the groups of a family hold millions of names
        seen: dict[str, str] = {}
        for group, names in groups.items():
            for name in sorted(names):
                if name in seen and seen[name] != group:
                    self.fail(f"{group}.{name}", f"{name!r} is also used in {seen[name]}",
                              "use distinct names for states, inputs, constants and indices")
                seen[name] = group

    def _rows(self, state_names: list[str]) -> list[FlatRow]:
        explicit: dict[str, FlatRow] = {}
        family_rows: dict[str, FlatRow] = {}
        known = set(state_names)
        for key, text in self.spec.dynamics.items():
            fam = split_family(key)
            path = f"dynamics.{key}"
            if fam and not fam[1].isdigit():
                base, idx = fam
                f = self.families.get(base)
                if f is None or f.index != idx:
                    self.fail(path, f"{key} is not a declared state family",
                              f"declare it under states as {base}[{idx}]")
                    continue
                for k in range(1, f.size + 1):
                    family_rows[f"{base}[{k}]"] = FlatRow(f"{base}[{k}]", text, {idx: k}, path)
            elif key not in known:
                self.fail(path, f"{key!r} is not a state", "dynamics keys must be state names")
            else:
                explicit[key] = FlatRow(key, text, {}, path)
        rows = []
        for name in state_names:
            row = explicit.get(name) or family_rows.get(name)
            if row is None:
                self.fail(f"dynamics.{name}", f"state {name} has no dynamics",
                          f"add a row `{name}: \"...\"` under dynamics")
            else:
                rows.append(row)
        return rows

    def _decomposition(self, dname: str, subs: list[SubsystemSpec], state_names: list[str],
                       input_names: list[str]) -> list[FlatSubsystem]:
        state_set, input_set = frozenset(state_names), frozenset(input_names)
        flat: list[FlatSubsystem] = []
        for k, sub in enumerate(subs):
            path = f"decompositions.{dname}[{k}]"
            fast: Callable[[int], Member | None] | None = None
            if sub.for_ is None:
                bindings: list[dict[str, int]] = [{}]
            elif sub.for_ not in self.spec.index:
                self.fail(f"{path}.for", f"index {sub.for_!r} is not declared",
                          "use a name from the index block")
                continue
            else:
                ispec = self.spec.index[sub.for_]
                assert not isinstance(ispec, int)
                fast = self._member_columns(sub, ispec.size, state_set, input_set)
                members = [] if fast is None else list(map(fast, range(ispec.size)))
                complete = [member for member in members if member is not None]
                if fast is not None and len(complete) == ispec.size:  # none needs a message
                    head = f"{path} ({sub.for_}="
                    flat += [FlatSubsystem(c, o, u, f"{head}{m})")
                             for m, (c, o, u) in enumerate(complete, 1)]
                    continue
                bindings = [{sub.for_: i} for i in range(1, ispec.size + 1)]
            for m, binding in enumerate(bindings):
                where = f"{path}" + (f" ({sub.for_}={binding[sub.for_]})" if sub.for_ else "")
                member = None if fast is None else fast(m)
                if member is not None:
                    flat.append(FlatSubsystem(*member, where))
                    continue
                controlled = self._names(sub.controlled, binding, state_set, f"{where}.controlled",
                                         "state", drop_out_of_range=False)
                observed = self._names(sub.observed, binding, state_set, f"{where}.observed",
                                       "state", drop_out_of_range=True)
                inputs = self._names(sub.inputs, binding, input_set, f"{where}.inputs", "input",
                                     drop_out_of_range=False)
                both = sorted(set(controlled) & set(observed))
                if both:
                    self.fail(f"{where}.observed", f"{', '.join(both)} also controlled here",
                              "a state is either controlled or observed in one subsystem")
                flat.append(FlatSubsystem(tuple(controlled), tuple(observed), tuple(inputs), where))
        self._check_partition(f"decompositions.{dname}", "controlled", state_names,
                              [s.controlled for s in flat], "states")
        self._check_partition(f"decompositions.{dname}", "inputs", input_names,
                              [s.inputs for s in flat], "inputs")
        return flat

    def _member_columns(self, sub: SubsystemSpec, size: int, states: frozenset[str],
                 inputs: frozenset[str]) -> Callable[[int], Member | None] | None:
        """For a `for:` subsystem: member m's (controlled, observed, inputs) when it needs no
        message (every name known, none listed twice, none both controlled and observed),
        else None, and the caller takes the path that reports why.  Every name is resolved
        for all members at once (`member_names`); None if some name cannot be."""
        assert sub.for_ is not None
        groups = []
        for names, known in ((sub.controlled, states), (sub.observed, states),
                             (sub.inputs, inputs)):
            columns = [member_names(str(t), sub.for_, size, self.families) for t in names]
            # A column is one plain name, or members of one declared family, which are
            # all declared or none are: its ends say whether every name is known.
            if any(c is None or (c and not (c[0] in known and c[-1] in known))
                   for c in columns):
                return None
            groups.append([c for c in columns if c is not None])
        ctl, obs, used = groups
        clash = _repeats(ctl + obs, size) | _repeats(used, size)
        rows_c, rows_o, rows_u = (list(zip(*g, strict=True)) if g else [()] * size
                                  for g in (ctl, obs, used))

        def member(m: int) -> Member | None:
            return None if clash[m] else (rows_c[m], rows_o[m], rows_u[m])

        return member

    def _names(self, raw: list[str], binding: dict[str, int], known: Collection[str], path: str,
               kind: str, *, drop_out_of_range: bool) -> list[str]:
        out: list[str] = []
        known_set = known if isinstance(known, set | frozenset) else set(known)
        for text in raw:
            try:
                name = resolve_name_string(str(text), binding, self.families)
            except OutOfRange as exc:
                if not drop_out_of_range:
                    self.fail(path, str(exc), "only observed neighbours past a line's end are "
                              "dropped; fix the controlled/inputs entry")
                continue
            except NameError_ as exc:
                self.fail(path, str(exc), f"write {'an' if kind == 'input' else 'a'} {kind} name "
                          f"such as those under {kind}s")
                continue
            if name not in known_set:
                self.fail(path, f"unknown {kind} {name!r}", f"use one of the names under {kind}s")
            elif name in out:
                self.fail(path, f"{name} is listed twice", "list each name once")
            else:
                out.append(name)
        return out

    def _check_partition(self, path: str, key: str, universe: list[str],
                         parts: list[tuple[str, ...]], section: str) -> None:
        count = Counter(chain.from_iterable(parts))  # counted in C: a family has millions
        if sum(count.values()) == len(count) == len(universe) and all(map(count.__contains__,
                                                                         universe)):
            return  # each name of the universe exactly once (its names are distinct)
        missing = [n for n in universe if n not in count]
        twice = [n for n in universe if count.get(n, 0) > 1]
        if missing:
            self.fail(path, f"the `{key}` sets are not a partition of the {section}: "
                      f"{_short(missing)} in no subsystem", f"put each of them in exactly one "
                      f"subsystem's `{key}`")
        if twice:
            self.fail(path, f"the `{key}` sets are not a partition of the {section}: "
                      f"{_short(twice)} in more than one subsystem",
                      f"keep each in exactly one subsystem's `{key}` (use `observed` to share "
                      "a state)" if key == "controlled" else "keep each in one subsystem")


_PAIRWISE_COLUMNS = 8


def _repeats(columns: list[list[str]], size: int) -> np.ndarray:
    """Per member, whether some name is in two of its columns (a family's member lists one
    name per column): pairs of columns compared in C, a million members at once."""
    if len(columns) > _PAIRWISE_COLUMNS:  # many names per member: a set per member
        width = len(columns)
        return np.fromiter((len(set(m)) != width for m in zip(*columns, strict=True)),
                           np.bool_, size)
    clash = np.zeros(size, dtype=np.bool_)
    for a, b in combinations(columns, 2):
        clash |= np.fromiter(map(eq, a, b), np.bool_, size)
    return clash


Member = tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]
"""(controlled, observed, inputs) of one subsystem, by name."""


def _short(names: list[str], most: int = 6) -> str:
    head = ", ".join(names[:most])
    return head + (f" and {len(names) - most} more" if len(names) > most else "")
