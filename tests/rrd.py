"""Reading rerun recordings (.rrd) in tests: rows per entity, a component's values by tick, and
``rerun rrd verify``."""

from __future__ import annotations

import subprocess
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

from rerun.chunk import RrdReader

RERUN = str(Path(sys.executable).parent / "rerun")


def rows_by_entity(path: Path) -> tuple[dict[str, int], set[str]]:
    """(temporal rows per entity path, entity paths with static data), paths without the '/'."""
    temporal: dict[str, int] = defaultdict(int)
    static: set[str] = set()
    for chunk in RrdReader(path).stream():
        entity = str(chunk.entity_path).lstrip("/")
        if chunk.is_static:
            static.add(entity)
        else:
            temporal[entity] += chunk.num_rows
    return dict(temporal), static


def rows(path: Path, entity: str, component: str) -> dict[int, Any]:
    """tick → the row's value of ``component`` for one entity's temporal chunks."""
    out: dict[int, Any] = {}
    for chunk in RrdReader(path).stream():
        if chunk.is_static or str(chunk.entity_path).lstrip("/") != entity:
            continue
        d = chunk.to_record_batch().to_pydict()
        out.update(zip(d["tick"], d[component], strict=True))
    return out


def verify(path: Path) -> None:
    r = subprocess.run(
        [RERUN, "rrd", "verify", str(path)], capture_output=True, text=True, check=False
    )
    assert r.returncode == 0, r.stdout + r.stderr
