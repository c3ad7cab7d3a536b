"""params.toml against the one declaration of its keys (pipeline/config/keys.py).

The shipped file must fit the declaration, every required key must be in it, and a bad value
anywhere is refused on load with one line naming the table, the key, the value given and what
is allowed (issue #15 item 12's examples among them), before any stage runs.
"""

from __future__ import annotations

import re
import tomllib
from typing import Any

import pytest

from pipeline.cli import run
from pipeline.config import DECLARATION, REQUIRED, check_values, load_params
from pipeline.config.keys import ARRAYS
from pipeline.errors import ConfigError


def _tables(params: dict[str, Any]) -> dict[str, list[dict[str, Any]]]:
    """Every declared table of ``params`` by dotted name (an array of tables: each entry)."""
    out: dict[str, list[dict[str, Any]]] = {}
    for path in DECLARATION:
        node: Any = params
        for part in path.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        if path in ARRAYS and isinstance(node, list):
            out[path] = node
        elif isinstance(node, dict):
            out[path] = [node]
    return out


SHIPPED = ("params.toml", "params-three.toml")
"""The params files the checkout ships (the default finger and the three-tendon one)."""


@pytest.mark.parametrize("name", SHIPPED)
def test_the_shipped_params_fit_the_declaration(repo_root, name):
    """Every table, key and value of each shipped params file is declared and allowed."""
    with open(repo_root / name, "rb") as fh:
        check_values(tomllib.load(fh))


@pytest.mark.parametrize("name", SHIPPED)
def test_every_declared_table_and_required_key_is_in_the_shipped_params(repo_root, name):
    """Each declared table appears in each shipped params file, with every key that has no default."""
    with open(repo_root / name, "rb") as fh:
        found = _tables(tomllib.load(fh))
    assert sorted(found) == sorted(DECLARATION)
    missing = [
        f"[{path}] {name}"
        for path, entries in found.items()
        for entry in entries
        for name, key in DECLARATION[path].items()
        if key.default is REQUIRED and name not in entry
    ]
    assert missing == []


def test_the_shipped_params_set_each_defaulted_key_to_its_declared_default(params_file):
    """A key with a declared default has that value in params.toml: one default per key, so
    leaving a key out of the file changes nothing."""
    with open(params_file, "rb") as fh:
        params = tomllib.load(fh)
    differ = []
    for path, tables in _tables(params).items():
        for key, value in (item for table in tables for item in table.items()):
            declared = DECLARATION[path].get(key)
            if declared is None or declared.default is REQUIRED or declared.default is None:
                continue
            want = (
                list(declared.default) if isinstance(declared.default, tuple) else declared.default
            )
            if value != want:
                differ.append(f"[{path}] {key} = {value!r}, declared {want!r}")
    assert differ == []


def test_every_declared_default_is_an_allowed_value():
    """A key's default passes its own declaration (None means: derived by its reader)."""
    from pipeline.config.check import check_value

    for path, keys in DECLARATION.items():
        for name, key in keys.items():
            if key.default is REQUIRED or key.default is None:
                continue
            value = list(key.default) if isinstance(key.default, tuple) else key.default
            check_value(f"[{path}]", name, key, value, None)


def _edit(text: str, table: str, key: str, value: str) -> str:
    """params.toml text with ``key = value`` in ``[table]`` (replacing the key's line)."""
    pattern = re.compile(rf"(\n\[{re.escape(table)}\]\n(?:[^\[].*\n|\n)*?){key} = [^\n]*\n")
    new, n = pattern.subn(lambda m: f"{m.group(1)}{key} = {value}\n", text, count=1)
    assert n == 1, (table, key)
    return new


BAD = [
    ("record", "grid", "5.5", "[record] grid = 5.5: expected an integer >= 0"),
    ("record", "grid", "true", "[record] grid = true: expected an integer >= 0"),
    ("record", "grid", '"nineteen"', '[record] grid = "nineteen": expected an integer >= 0'),
    ("fit", "ridge", '"none"', '[fit] ridge = "none": expected a number >= 0'),
    ("compute", "workers", '"all"', '[compute] workers = "all": expected an integer >= 0'),
    (
        "validate",
        "regions",
        '"many"',
        '[validate] regions = "many": expected a list, each value an integer >= 1',
    ),
    (
        "export",
        "reach_tolerance_mm",
        '"1mm"',
        '[export] reach_tolerance_mm = "1mm": expected a number > 0 [mm]',
    ),
    (
        "rig.motors",
        "min_steps",
        "[-1000, -1000, -1000]",
        "[rig.motors] min_steps = [-1000, -1000, -1000]: 3 values for 2 motors",
    ),
    (
        "record",
        "jpeg_quality",
        "101",
        "[record] jpeg_quality = 101: expected an integer >= 1 and <= 100",
    ),
    ("cameras", "count", "5", "[cameras] count = 5: expected an integer >= 1 and <= 4"),
    ("cameras.noise", "enabled", "1", "[cameras.noise] enabled = 1: expected true or false"),
    (
        "validate",
        "partitions",
        '["grid", "voronoi"]',
        "[validate] partitions = [\"grid\", \"voronoi\"]: expected a list, each value one of ['grid', 'kmeans', 'tree']",
    ),
    (
        "rig.finger",
        "mount_d1",
        "[1.0, 0.0]",
        "[rig.finger] mount_d1 = [1.0, 0.0]: 2 values; expected a list of 3",
    ),
    ("serial", "max_speed", "[1, 2, 3]", "[serial] max_speed = [1, 2, 3]: 3 values for 2 motors"),
]


@pytest.mark.parametrize(("table", "key", "value", "message"), BAD)
def test_a_bad_value_is_one_line_naming_table_key_value_and_what_is_allowed(
    params_file, tmp_path, table, key, value, message
):
    """load_params refuses the value with one ConfigError line that starts as expected."""
    bad = tmp_path / "bad.toml"
    bad.write_text(_edit(params_file.read_text(), table, key, value))
    with pytest.raises(ConfigError) as e:
        load_params(bad)
    assert "\n" not in str(e.value)
    assert str(e.value).startswith(message), str(e.value)


@pytest.mark.parametrize(
    ("table", "key", "value"),
    [
        ("record", "grid", "5.5"),
        ("fit", "ridge", '"none"'),
        ("compute", "workers", '"all"'),
        ("record", "grid", "true"),
        ("validate", "regions", '"many"'),
        ("export", "reach_tolerance_mm", '"1mm"'),
        ("record", "grid", '"nineteen"'),
    ],
)
def test_softik_refuses_a_badly_typed_value_in_one_line_and_exits_1(
    params_file, tmp_path, capsys, table, key, value
):
    """Issue #15 item 12: each badly typed value stops softik with one line naming table and key."""
    bad = tmp_path / "bad.toml"
    bad.write_text(_edit(params_file.read_text(), table, key, value))
    out = tmp_path / "x.mcap"
    assert run(["--params", str(bad), "record", "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: [{table}] {key} = {value}: expected"), err
    assert not out.exists()


def test_a_bool_is_not_a_number_and_a_number_is_not_a_bool():
    """grid = true and enabled = 1 are refused although Python's True is an int."""
    for table, key, value in (("record", "grid", True), ("cameras.noise", "enabled", 1)):
        top, *rest = table.split(".")
        params: dict[str, Any] = {top: {}}
        node = params[top]
        for part in rest:
            node = node.setdefault(part, {})
        node[key] = value
        with pytest.raises(ConfigError, match=rf"^\[{re.escape(table)}\] {key} = "):
            check_values(params)


def test_the_declared_choices_are_the_ones_the_code_accepts():
    """The choices of a name are the constants the readers check against (one list each)."""
    from pipeline.cameras.camera import DISTORTION_MODELS
    from pipeline.config.extract import MODES
    from pipeline.models.fit import BORROW, PARTITIONS
    from pipeline.recording.layout import COLOR_FORMATS, DEPTH_FORMATS
    from pipeline.rig.board.config import BACKENDS, PROTOCOLS
    from pipeline.validate.summary import SELECT_BY

    d = DECLARATION
    assert d["extract"]["mode"].choices == MODES
    assert d["fit"]["borrow"].choices == BORROW
    assert d["validate"]["partitions"].choices == PARTITIONS
    assert d["record"]["color_format"].choices == COLOR_FORMATS
    assert d["record"]["depth_format"].choices == DEPTH_FORMATS
    assert d["serial"]["protocol"].choices == PROTOCOLS
    assert d["serial"]["backend"].choices == BACKENDS
    assert d["cameras"]["distortion"].choices == DISTORTION_MODELS
    assert d["validate"]["select_by"].choices == SELECT_BY


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[record]\ngrid = 1979-05-27\n", '[record] grid = "1979-05-27": expected an integer'),
        ("rig = 3\n", "params.toml entry 'rig' must be a table, not int"),
        ("[cameras]\nnoise = 3\n", "params.toml entry 'cameras.noise' must be a table, not int"),
    ],
)
def test_odd_toml_values_are_one_line_errors_too(tmp_path, text, message):
    """A TOML date, or a value where a table belongs, is refused in one line, not a traceback."""
    bad = tmp_path / "odd.toml"
    bad.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_params(bad)
    assert str(e.value).startswith(message), str(e.value)
