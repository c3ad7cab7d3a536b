"""Parameters are parsed once, inside pipeline/config/: no other module reads raw tables.

The raw-table readers (``section``, ``check_keys``, ``rig_table``) turn a ``params.toml``
table into checked values; outside :mod:`pipeline.config` a stage receives what they built
(a frozen config), so there is one place where each table is read.
"""

from __future__ import annotations

import ast

from tests.conftest import REPO

READERS = {"section", "check_keys", "rig_table"}

NOT_YET: set[str] = set()
"""Modules that still read their own tables (to move into pipeline/config/). Empty since
``[rig.instance]`` moved to :func:`pipeline.config.rig.gap_from_params`; it may only shrink."""


def _readers_used(path) -> set[str]:
    """The raw-table readers a module calls or imports."""
    used = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call):
            f = node.func
            name = (
                f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
            )
            if name in READERS:
                used.add(name)
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("pipeline.config"):
            used |= {a.name for a in node.names} & READERS
    return used


def test_only_pipeline_config_reads_raw_params_tables():
    """No module outside pipeline/config/ (and the shrinking NOT_YET list) calls or imports
    section, check_keys or rig_table."""
    found = {}
    for path in sorted((REPO / "pipeline").rglob("*.py")):
        rel = path.relative_to(REPO).as_posix()
        if rel.startswith("pipeline/config/"):
            continue
        used = _readers_used(path)
        if used:
            found[rel] = sorted(used)
    assert sorted(set(found) - NOT_YET) == [], found
    assert sorted(NOT_YET - set(found)) == [], "parsed in pipeline/config/ now: drop from NOT_YET"


SHARED = (
    "DECLARATION",
    "MOVED",
    "PARTITIONS",
    "BOX_PARTITIONS",
    "POLICIES",
    "DEFAULT_POLICY",
    "ARUCO_DICTIONARIES",
    "PARAM_TABLES",
    "DISTORTION_MODELS",
)
"""Names of facts that many modules use: the keys, the partition names and the box-region ones, the IK policies and
the default one, the ArUco dictionaries, the tables a recording stores, the distortion models."""


def _assigned_at_top(path) -> set[str]:
    names = set()
    for node in ast.parse(path.read_text()).body:
        targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
        names |= {t.id for t in targets if isinstance(t, ast.Name)}
    return names


def test_each_shared_fact_is_defined_in_one_module():
    """Each of SHARED is assigned at the top of exactly one module (the others import it), and
    the markers' dictionary is a key of one table only."""
    from pipeline.config import DECLARATION

    homes: dict[str, list[str]] = {name: [] for name in SHARED}
    for path in sorted((REPO / "pipeline").rglob("*.py")):
        for name in _assigned_at_top(path) & set(SHARED):
            homes[name].append(path.relative_to(REPO).as_posix())
    assert {name: len(where) for name, where in homes.items()} == dict.fromkeys(SHARED, 1), homes
    assert [table for table, keys in DECLARATION.items() if "dictionary" in keys] == ["rig.markers"]
