"""``NAME=VALUE,NAME=VALUE`` texts (``--x0``, ``--slice``): the one parser of them."""

from __future__ import annotations

import math
from collections.abc import Sequence

from symctl.errors import BadInput


def parse_assignments(text: str | None, what: str, names: Sequence[str] | None = None, *,
                      require_all: bool = False) -> dict[str, float]:
    """``"a=1.5, b=2"`` -> ``{"a": 1.5, "b": 2.0}`` (in the order written).

    Parameters
    ----------
    text : the assignments, separated by commas (None or "" give no assignment).
    what : the option the text came from, leading every message (``--x0``).
    names : the names allowed (None: any name; the caller checks them).
    require_all : every one of `names` must be given.

    Returns
    -------
    dict of name -> finite float.  BadInput names what is wrong: a part that is not
    NAME=VALUE, an unknown name, a name given twice, a value that is not a finite number,
    a missing name.
    """
    values: dict[str, float] = {}
    for raw in (text or "").split(","):
        part = raw.strip()
        if not part:
            continue
        name, eq, num = part.partition("=")
        name = name.strip()
        if not eq:
            example = names[0] if names else "NAME"
            raise BadInput(f"{what}: {part!r} is not NAME=VALUE (e.g. {what} {example}=1.5)")
        if names is not None and name not in names:
            raise BadInput(f"{what}: unknown name {name!r} (the names are: {', '.join(names)})")
        if name in values:
            raise BadInput(f"{what}: {name} is given twice")
        try:
            value = float(num)
        except ValueError:
            raise BadInput(f"{what}: {name}={num.strip()!r} is not a number") from None
        if not math.isfinite(value):
            raise BadInput(f"{what}: {name} must be finite")
        values[name] = value
    missing = [n for n in names or () if n not in values] if require_all else []
    if missing:
        raise BadInput(f"{what}: missing {', '.join(missing)} (give every component as "
                       "NAME=VALUE, separated by commas)")
    return values
