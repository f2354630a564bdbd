"""Field paths into scenario and summary documents: ``consists[1].speed_kmh`` read and written.

The one path grammar of sweeps and of ``sc.replace`` (``drawbar/_scenario_edit.py``): names joined by
dots, each followed by any number of ``[index]``.
"""
from __future__ import annotations

import re

_SEG = re.compile(r"([A-Za-z_][A-Za-z0-9_\-]*)((?:\[\d+\])*)")


def parse_path(path: str) -> list[str | int]:
    """``consists[1].speed_kmh`` -> ``['consists', 1, 'speed_kmh']``; raises ValueError if malformed."""
    parts: list[str | int] = []
    for seg in path.split("."):
        m = _SEG.fullmatch(seg)
        if m is None:
            raise ValueError(f"malformed path {path!r}: expected names and [index] joined by dots")
        parts.append(m.group(1))
        parts += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return parts


def set_path(doc: dict, parts: list, value) -> None:
    """Write ``value`` at ``parts`` of ``doc`` in place, creating missing tables; KeyError where a list
    index does not exist or a step leads into a scalar. A vehicle given by name (``"wagon"``) becomes
    the table ``{"type": "wagon"}`` when a path goes into it."""
    cur = doc
    for k, nxt in zip(parts[:-1], parts[1:]):
        if isinstance(k, int):
            if not isinstance(cur, list) or k >= len(cur):
                raise KeyError(k)
            if isinstance(cur[k], str) and isinstance(nxt, str):  # "wagon" shorthand -> table
                cur[k] = {"type": cur[k]}
            cur = cur[k]
        else:
            if not isinstance(cur, dict):
                raise KeyError(k)
            cur = cur.setdefault(k, {} if isinstance(nxt, str) else [])
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(cur, list) or last >= len(cur):
            raise KeyError(last)
        cur[last] = value
    else:
        if not isinstance(cur, dict):
            raise KeyError(last)
        cur[last] = value


def lookup(doc, path: str):
    """The value at ``path`` of a document, or None where there is none."""
    cur = doc
    for k in parse_path(path):
        try:
            cur = cur[k]
        except (KeyError, IndexError, TypeError):
            return None
    return cur
