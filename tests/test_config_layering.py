"""Parameters are parsed once, inside pipeline/config/: no other module reads raw tables.

The raw-table readers (``section``, ``check_keys``, ``rig_table``, ``from_table``) turn a
``params.toml`` table into checked values; outside :mod:`pipeline.config` a stage receives what
they built (a frozen config), so there is one place where each table is read.
"""

from __future__ import annotations

import ast

from tests.conftest import REPO

READERS = {"section", "check_keys", "rig_table", "from_table"}

NOT_YET: set[str] = set()
"""Modules that still read their own tables (to move into pipeline/config/). Empty since
``[rig.instance]`` moved to :func:`pipeline.config.rig.gap_from_params`; it may only shrink."""


def _readers_used(source: str) -> set[str]:
    """The raw-table readers a module calls or imports from :mod:`pipeline.config`.

    ``from_table`` is also the name of a shape table's reader (``FitData.from_table``), so it
    counts as a bare call, an import from :mod:`pipeline.config`, or a call on a module
    imported from there (``tables.from_table``); the others count however they are called.
    """
    tree = ast.parse(source)
    config_modules = set()  # names bound to pipeline.config or one of its modules
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            config_modules |= {
                (a.asname or a.name) for a in node.names if a.name.startswith("pipeline.config")
            }
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("pipeline"):
            names = [a for a in node.names if node.module != "pipeline" or a.name == "config"]
            if node.module == "pipeline" or node.module.startswith("pipeline.config"):
                config_modules |= {a.asname or a.name for a in names}
    used = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Name) and f.id in READERS:
                used.add(f.id)
            elif isinstance(f, ast.Attribute) and f.attr in READERS:
                on = ast.unparse(f.value)
                if f.attr != "from_table" or on in config_modules:
                    used.add(f.attr)
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("pipeline.config"):
            used |= {a.name for a in node.names} & READERS
    return used


def test_only_pipeline_config_reads_raw_params_tables():
    """No module outside pipeline/config/ (and the shrinking NOT_YET list) calls or imports
    section, check_keys, rig_table or from_table."""
    found = {}
    for path in sorted((REPO / "pipeline").rglob("*.py")):
        rel = path.relative_to(REPO).as_posix()
        if rel.startswith("pipeline/config/"):
            continue
        used = _readers_used(path.read_text())
        if used:
            found[rel] = sorted(used)
    assert sorted(set(found) - NOT_YET) == [], found
    assert sorted(NOT_YET - set(found)) == [], "parsed in pipeline/config/ now: drop from NOT_YET"


def test_the_reader_check_catches_a_config_reading_its_own_table():
    """A config class reading its table with ``from_table`` (imported, or on a config module)
    is reported; a shape table's ``FitData.from_table`` is not."""
    source = (
        "from pipeline.config import from_table\n"
        "from pipeline.config import tables\n"
        "class RecordConfig:\n"
        "    @classmethod\n"
        "    def from_table(cls, table): return from_table(cls, table, 'record')\n"
        "def read(t): return tables.from_table(RecordConfig, t, 'record')\n"
        "def data(table): return FitData.from_table(table)\n"
    )
    assert _readers_used(source) == {"from_table"}
    assert _readers_used("def data(table): return FitData.from_table(table)\n") == set()
    assert _readers_used("import pipeline.config.tables as t\nt.from_table(C, {}, 'x')\n") == {
        "from_table"
    }
    assert _readers_used("def f(p): return p.section('record')\n") == {"section"}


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


PARSERS = {
    "board_config",
    "camera_config",
    "camera_count",
    "camera_table",
    "cluster_from_params",
    "compute_config",
    "config_from_params",
    "evaluate_config",
    "export_config",
    "gap_config",
    "gap_from_params",
    "load_params",
    "load_reference_markers",
    "motor_limits",
    "realsense_config",
    "record_config",
    "record_from_table",
    "rig_config",
    "serial_config",
    "settings_from_params",
    "solver_from_params",
    "spec_from_params",
    "strike_config",
    "validate_config",
}
"""The functions of :mod:`pipeline.config` that turn raw tables into typed configs: only the
config package builds them (through :class:`pipeline.config.Params`) and the CLI calls them."""

RAW = {"dict", "Dict", "Mapping", "MutableMapping", "Any"}
"""Annotations of a raw parsed file (or of one of its tables)."""

EDGES = ("pipeline/config/", "pipeline/cli/")
"""Where the file is read and parsed: the config package and the command line."""

FORMAT_FIELDS = {("pipeline/table.py", "make_table", "params")}
"""Parameters named after a field of a file format, not the parsed file: a shape table's
recorded ``params``."""

TABLES_NOT_YET: set[tuple[str, str, str]] = set()
"""(module, function, parameter) that still take a raw params table; empty, and may only stay so."""
PARSERS_NOT_YET: set[tuple[str, str]] = set()
"""(module, parser) still called below the edge; empty, and may only stay so."""


def _raw_annotation(node: ast.expr | None) -> bool:
    """True for no annotation or one naming a raw mapping (``dict[str, Any]``, ``Mapping``)."""
    if node is None:
        return True
    names = {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}
    names |= {n.attr for n in ast.walk(node) if isinstance(n, ast.Attribute)}
    if isinstance(node, ast.Constant) and isinstance(node.value, str):  # "dict[str, Any]"
        names |= set(node.value.replace("[", " ").replace("]", " ").replace("|", " ").split())
    return bool(names & RAW)


def raw_params_uses(
    rel: str, source: str
) -> tuple[set[tuple[str, str, str]], set[tuple[str, str]]]:
    """In one module: the (module, function, parameter) taking a raw params mapping (a
    parameter named ``params`` or ``*_params`` left unannotated or annotated as a dict,
    Mapping or Any), and the (module, parser) it calls or imports."""
    takes, calls = set(), set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            args = node.args
            for a in [*args.posonlyargs, *args.args, *args.kwonlyargs]:
                named = a.arg == "params" or a.arg.endswith("_params")
                if named and _raw_annotation(a.annotation):
                    takes.add((rel, node.name, a.arg))
        elif isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Name) and f.id in PARSERS:  # Params' methods are the way
                calls.add((rel, f.id))
    return takes, calls


def test_below_the_edge_functions_take_typed_configs_not_the_parsed_file():
    """Outside pipeline/config/ and pipeline/cli/ no function takes the raw parsed file (a
    ``params`` mapping) and none calls a table parser: the edge builds a Params and hands it,
    or a stage's typed config, down (the NOT_YET lists may only shrink)."""
    takes, calls = set(), set()
    for path in sorted((REPO / "pipeline").rglob("*.py")):
        rel = path.relative_to(REPO).as_posix()
        if not rel.startswith(EDGES):
            t, c = raw_params_uses(rel, path.read_text())
            takes |= t
            calls |= c
    assert (
        sorted(takes - TABLES_NOT_YET - FORMAT_FIELDS) == []
        and sorted(calls - PARSERS_NOT_YET) == []
    )
    assert sorted(TABLES_NOT_YET - takes) == [], "takes a typed config now: drop from NOT_YET"
    assert sorted(PARSERS_NOT_YET - calls) == [], "parsed above now: drop from NOT_YET"


def test_the_layering_check_catches_a_function_taking_the_raw_file():
    """A library function taking ``params: dict[str, Any]``, an unannotated ``params``, or
    calling ``spec_from_params`` is reported; one taking ``params: Params`` is not."""
    source = (
        "from pipeline.config.rig import spec_from_params\n"
        "def load(params: dict[str, Any], seed: int) -> None: ...\n"
        "def old(params): return spec_from_params(params)\n"
        "def quoted(rig_params: 'Mapping[str, Any]') -> None: ...\n"
        "def fine(params: Params, table: dict[str, Any]) -> None: ...\n"
    )
    takes, calls = raw_params_uses("pipeline/x.py", source)
    assert takes == {
        ("pipeline/x.py", "load", "params"),
        ("pipeline/x.py", "old", "params"),
        ("pipeline/x.py", "quoted", "rig_params"),
    }
    assert calls == {("pipeline/x.py", "spec_from_params")}


MUTABLE = {"dict", "Dict", "list", "List", "set", "Set", "MutableMapping", "MutableSequence"}
"""Annotations of a value that can be changed in place."""
CONFIGS = {
    "FitTable",
    "FingerSpec",
    "NoiseModel",
    "Params",
    "RealityGap",
    "Selection",
    "VirtualLine",
}
"""Configs whose name does not end in ``Config`` or ``Settings``."""


def _is_frozen(node: ast.ClassDef) -> bool:
    """A ``@dataclass(frozen=True)`` or a NamedTuple."""
    for d in node.decorator_list:
        if isinstance(d, ast.Call) and ast.unparse(d.func).endswith("dataclass"):
            if any(k.arg == "frozen" and ast.unparse(k.value) == "True" for k in d.keywords):
                return True
    return any(ast.unparse(b).endswith("NamedTuple") for b in node.bases)


def mutable_config_fields(rel: str, source: str) -> set[tuple[str, str, str]]:
    """The (module, config, field) of a frozen config whose field is annotated as a dict, list
    or set (or made by ``field(default_factory=dict)``): a frozen config must be read-only
    through and through."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.ClassDef) or not _is_frozen(node):
            continue
        if not (node.name.endswith(("Config", "Settings")) or node.name in CONFIGS):
            continue
        for stmt in node.body:
            if not isinstance(stmt, ast.AnnAssign) or not isinstance(stmt.target, ast.Name):
                continue
            names = {n.id for n in ast.walk(stmt.annotation) if isinstance(n, ast.Name)}
            if isinstance(stmt.annotation, ast.Constant):  # "dict[str, Any]"
                names |= set(str(stmt.annotation.value).replace("[", " ").split())
            factory = stmt.value is not None and any(
                k.arg == "default_factory" and ast.unparse(k.value) in MUTABLE
                for n in ast.walk(stmt.value)
                if isinstance(n, ast.Call)
                for k in n.keywords
            )
            if names & MUTABLE or factory:
                found.add((rel, node.name, stmt.target.id))
    return found


def test_frozen_configs_hold_no_dict_list_or_set():
    """No frozen config (dataclass or NamedTuple) in pipeline/ has a field typed as a dict,
    list or set: what it carries to record is JSON text or a read-only mapping."""
    found = set()
    for path in sorted((REPO / "pipeline").rglob("*.py")):
        found |= mutable_config_fields(path.relative_to(REPO).as_posix(), path.read_text())
    assert sorted(found) == []


def test_the_frozen_config_check_catches_a_dict_field():
    """A dict-typed field of a frozen config dataclass or NamedTuple is reported, as is a
    ``default_factory=dict``; a read-only Mapping field, or a dict in a result, is not."""
    source = (
        "@dataclass(frozen=True)\n"
        "class BoardConfig:\n"
        "    port: str = ''\n"
        "    extra: dict[str, Any] = field(default_factory=dict, compare=False)\n"
        "    more: Any = field(default_factory=list)\n"
        "class ExtractConfig(NamedTuple):\n"
        "    params: 'dict[str, Any]'\n"
        "    recorded: Mapping[str, Any]\n"
        "@dataclass(frozen=True)\n"
        "class StudyResult:\n"
        "    rows: list[dict[str, Any]]\n"
        "@dataclass\n"
        "class LooseConfig:\n"
        "    rows: list[int]\n"
    )
    assert mutable_config_fields("pipeline/x.py", source) == {
        ("pipeline/x.py", "BoardConfig", "extra"),
        ("pipeline/x.py", "BoardConfig", "more"),
        ("pipeline/x.py", "ExtractConfig", "params"),
    }


TABLE_CALLS = {"table", "tables"}
""":class:`~pipeline.config.Params` methods that hand out raw tables (to record or hash)."""


def _is_table_call(node: ast.AST) -> bool:
    f = node.func if isinstance(node, ast.Call) else None
    return isinstance(f, ast.Attribute) and f.attr in TABLE_CALLS


def _raw(node: ast.AST, names: set[str]) -> bool:
    """A raw table: a ``.table()``/``.tables()`` call, or a name one was assigned to."""
    return _is_table_call(node) or (isinstance(node, ast.Name) and node.id in names)


def raw_table_reads(rel: str, source: str) -> set[tuple[str, int]]:
    """The (module, line) where a raw table from ``Params.table()`` / ``tables()`` is read:
    subscripted or asked ``.get``/``.pop``/``.setdefault``/``.items``, directly or through a
    name it was assigned to. Handing the table on whole (to record it, to hash it) is not."""
    found = set()
    for fn in ast.walk(ast.parse(source)):
        if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef | ast.Module):
            continue
        names = {
            t.id
            for node in ast.walk(fn)
            if isinstance(node, ast.Assign) and _is_table_call(node.value)
            for t in node.targets
            if isinstance(t, ast.Name)
        }

        for node in ast.walk(fn):
            if isinstance(node, ast.Subscript) and _raw(node.value, names):
                found.add((rel, node.lineno))
            elif (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Attribute)
                and node.func.attr in {"get", "pop", "setdefault", "items", "keys", "values"}
                and _raw(node.func.value, names)
            ):
                found.add((rel, node.lineno))
    return found


def test_below_the_edge_no_raw_table_is_read_key_by_key():
    """Outside pipeline/config/ and pipeline/cli/ a table from Params.table() or tables() is
    only handed on whole (recorded, hashed), never read key by key: its reader is in
    pipeline/config/."""
    found = set()
    for path in sorted((REPO / "pipeline").rglob("*.py")):
        rel = path.relative_to(REPO).as_posix()
        if not rel.startswith(EDGES):
            found |= raw_table_reads(rel, path.read_text())
    assert sorted(found) == []


def test_the_raw_table_check_catches_a_key_read_below_the_edge():
    """A key read from Params.table() (directly or through a name) is reported, as the gap
    report's [rig.instance] and the recorder's [serial] were; hashing a table is not."""
    source = (
        "def report(params):\n"
        "    x = {k: params.table('rig.instance')[k] for k in ('seed',)}\n"
        "    content = params.tables()\n"
        "    content.get('serial', {}).pop('port', None)\n"
        "    return params_hash(params.table('rig')), x\n"
    )
    assert raw_table_reads("pipeline/x.py", source) == {("pipeline/x.py", 2), ("pipeline/x.py", 4)}
