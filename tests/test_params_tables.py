"""Every table of params.toml refuses a misspelt key or sub-table with the same one-line error.

The tests walk the checkout's params.toml: each table found there (tables, the ``[rig]`` and
``[demo]`` groups, arrays of tables) gets a bogus key, and the code that reads that table must
refuse it. A table added to params.toml without a reader here, or whose reader does not check
it, fails these tests.
"""

from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from pipeline.cli import run
from pipeline.config import TABLES, check_keys, from_table, load_params
from pipeline.config.board import board_config
from pipeline.config.cameras import load_reference_markers
from pipeline.config.compute import cluster_from_params
from pipeline.config.evaluate import evaluate_config, gap_config
from pipeline.config.export import export_config
from pipeline.config.extract import settings_from_params
from pipeline.config.fit import config_from_params
from pipeline.config.params import Params
from pipeline.config.record import record_from_table
from pipeline.config.rig import gap_from_params, solver_from_params, spec_from_params
from pipeline.config.rig_cameras import camera_config, realsense_config
from pipeline.config.validate import validate_config
from pipeline.demo.strike import run_strikes
from pipeline.errors import ConfigError, SoftIKError
from pipeline.export import export_bundle
from pipeline.models.fit import FitConfig

KEY, TABLE = "misspelt_key", "misspelt_table"


def _is_array(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _table_paths(node: dict[str, Any], prefix: str = "") -> list[str]:
    """The dotted path of every table (and array of tables) under ``node``."""
    paths = []
    for key, value in node.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            paths += [path, *_table_paths(value, f"{path}.")]
        elif _is_array(value):
            paths.append(path)
            for entry in value:
                paths += [p for p in _table_paths(entry, f"{path}.") if p not in paths]
    return paths


def _reader_of(tmp: Path) -> dict[str, Any]:
    """The code that reads each table, as ``params -> anything``."""
    missing = tmp / "missing"  # export and demo stop at their missing input after the params
    return {
        "rig": spec_from_params,
        "rig.cube": spec_from_params,
        "rig.finger": spec_from_params,
        "rig.tendons": spec_from_params,
        "rig.motors": spec_from_params,
        "rig.markers": spec_from_params,
        "rig.instance": gap_from_params,
        "rig.solver": solver_from_params,
        "cameras": camera_config,
        "cameras.scene": camera_config,
        "cameras.noise": camera_config,
        "cameras.poses": camera_config,
        "cameras.reference_markers": load_reference_markers,
        "cameras.reference_markers.markers": load_reference_markers,
        "cameras.realsense": lambda p: realsense_config(camera_config(p).table),
        "serial": board_config,
        "serial.virtual": board_config,
        "record": lambda p: record_from_table(p["record"]),
        "extract": settings_from_params,
        "extract.detect": settings_from_params,
        "extract.markers": settings_from_params,
        "extract.fusion": settings_from_params,
        "extract.registration": settings_from_params,
        "extract.centerline": settings_from_params,
        "fit": lambda p: config_from_params(p["fit"]),
        "validate": lambda p: validate_config(p["validate"], FitConfig()),
        "export": lambda p: export_bundle(
            missing / "m.model.npz", missing / "b.npz", export_config(p["export"])
        ),
        "evaluate": lambda p: evaluate_config(p["evaluate"]),
        "evaluate.gap": lambda p: gap_config(p["evaluate"]["gap"]),
        "demo": lambda p: run_strikes(
            missing / "bundle.npz", missing / "strike.mcap", Params.of(p)
        ),
        "demo.strike": lambda p: run_strikes(
            missing / "bundle.npz", missing / "strike.mcap", Params.of(p)
        ),
        "compute": lambda p: cluster_from_params(p["compute"]),
    }


def _checkout_tables() -> list[str]:
    with open(Path(__file__).resolve().parent.parent / "params.toml", "rb") as fh:
        return _table_paths(tomllib.load(fh))


def _with(params: dict[str, Any], path: str, name: str, value: Any) -> tuple[dict[str, Any], str]:
    """A copy of ``params`` with ``name = value`` in the table ``path`` (in the last entry of an
    array of tables), and the start of the name its reader gives that table."""
    p = copy.deepcopy(params)
    node: Any = p
    for part in path.split("."):
        node = node[part]
    if isinstance(node, list):
        node[-1][name] = value
        return p, ""  # "[[cameras.poses]] #3" or "[cameras.reference_markers] markers[9]"
    node[name] = value
    return p, f"[{path}]"


def _refusal(params: dict[str, Any], path: str, tmp: Path) -> str:
    readers = _reader_of(tmp)
    if path not in readers:
        pytest.fail(f"params.toml has a table [{path}] this test does not know the reader of")
    with pytest.raises(ConfigError) as e:
        result = readers[path](params)
        for camera in result if isinstance(result, list) else ():
            camera.close()
    message = str(e.value)
    assert "\n" not in message
    return message


def _names_the_table(message: str, shown: str, path: str) -> bool:
    head = message.split(" has unknown ")[0]
    if shown:
        return head == shown
    parent, last = path.rsplit(".", 1)
    return last in head and (f"[[{path}]]" in head or f"[{parent}]" in head)


@pytest.mark.parametrize("path", _checkout_tables())
def test_a_misspelt_key_in_any_table_is_refused_by_its_reader(params_file, tmp_path, path):
    """A bogus key in the table is one ConfigError line naming the table, the key and the known keys."""
    params, shown = _with(load_params(params_file), path, KEY, 3)
    message = _refusal(params, path, tmp_path)
    assert f" has unknown keys ['{KEY}']; known: [" in message, message
    assert _names_the_table(message, shown, path), message


@pytest.mark.parametrize("path", _checkout_tables())
def test_a_misspelt_sub_table_in_any_table_is_refused_by_its_reader(params_file, tmp_path, path):
    """A bogus sub-table ([rig.fingr] and the like) is one ConfigError line naming the known tables."""
    params, shown = _with(load_params(params_file), path, TABLE, {"x": 1})
    message = _refusal(params, path, tmp_path)
    assert f" has unknown tables ['{TABLE}']; known: [" in message, message
    assert _names_the_table(message, shown, path), message


def test_the_checkout_params_pass_every_reader(params_file, tmp_path):
    """The shipped params.toml passes every table's check (the control of the tests above)."""
    params = load_params(params_file)
    for path, read in _reader_of(tmp_path).items():
        try:
            result = read(params)
        except ConfigError as e:
            pytest.fail(f"[{path}]: {e}")
        except SoftIKError:  # export and demo: their missing input, after the params passed
            assert path in ("export", "demo", "demo.strike"), path
        else:
            for camera in result if isinstance(result, list) else ():
                camera.close()


def test_the_known_top_level_tables_are_those_of_the_checkout(params_file):
    """params.TABLES, which load_params accepts, lists exactly the checkout's top-level tables."""
    with open(params_file, "rb") as fh:
        assert sorted(tomllib.load(fh)) == sorted(TABLES)


@pytest.mark.parametrize(
    ("line", "message"),
    [
        (f"[{TABLE}]\nx = 1\n", f"has unknown tables ['{TABLE}']; known: {sorted(TABLES)}"),
        (f"{KEY} = 1\n", f"has unknown keys ['{KEY}']; known: []"),
    ],
)
def test_load_params_refuses_an_unknown_top_level_table_or_key(
    params_file, tmp_path, line, message
):
    """A top-level table that is no stage's, or a stray top-level key, fails on load in one line."""
    bad = tmp_path / "bad.toml"
    bad.write_text(line + params_file.read_text())
    with pytest.raises(ConfigError) as e:
        load_params(bad)
    assert str(e.value) == f"the top level of params.toml {message}"


def test_serial_sub_tables_are_the_backends_and_not_unknown_keys(params_file):
    """[serial.virtual] passes the [serial] key check and reaches the board config."""
    params, _ = _with(load_params(params_file), "serial.virtual", "time_scale", 10.0)
    assert board_config(params).extra["virtual"]["time_scale"] == 10.0


@dataclass(frozen=True)
class _Pair:
    a: int = 1
    b: int = 2


def test_from_table_applies_overrides_but_ignores_none():
    """Non-None overrides replace the table's values; None leaves them."""
    assert from_table(_Pair, {"a": 5}, "pair", a=None, b=7) == _Pair(5, 7)


def test_check_keys_accepts_a_table_of_known_keys_only():
    """Known keys, or none at all, pass; the check does not ask for every key."""
    check_keys({"a": 1}, ("a", "b"), "pair")
    check_keys({}, ("a", "b"), "pair")
    with pytest.raises(
        ConfigError, match=r"^\[pair\] has unknown keys \['c'\]; known: \['a', 'b'\]$"
    ):
        check_keys({"a": 1, "c": 2}, ("b", "a"), "pair")


def test_check_keys_tells_unknown_tables_from_unknown_keys():
    """Known sub-tables pass; an unknown one is named with the known tables, an unknown key first."""
    check_keys({"a": 1, "t": {"x": 1}}, ("a",), "pair", tables=("t",))
    with pytest.raises(ConfigError, match=r"^\[pair\] has unknown tables \['u'\]; known: \['t'\]$"):
        check_keys({"u": {"x": 1}}, ("a",), "pair", tables=("t",))
    with pytest.raises(ConfigError, match=r"^\[pair\] has unknown keys \['c'\]; known: \['a'\]$"):
        check_keys({"u": [{"x": 1}], "c": 2}, ("a",), "pair", tables=("t",))
    with pytest.raises(ConfigError, match=r"^\[\[pairs\]\] #2 has unknown keys \['c'\]"):
        check_keys({"c": 2}, ("a",), "[[pairs]] #2")


@pytest.mark.parametrize(
    ("table", "line", "error"),
    [
        (
            "rig.finger",
            "youngs = 1e6",
            "[rig.finger] has unknown keys ['youngs']; known: ['density',",
        ),
        ("record", "gird = 3", "[record] has unknown keys ['gird']; known: ["),
    ],
)
def test_cli_names_a_misspelt_key_in_one_line(params_file, tmp_path, capsys, table, line, error):
    """softik record with a misspelt key exits 1 with one error line and writes nothing."""
    header = f"\n[{table}]\n"
    text = params_file.read_text()
    assert header in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(header, f"{header}{line}\n", 1))
    out = tmp_path / "x.mcap"
    assert run(["--params", str(bad), "record", "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {error}"), err
    assert not out.exists() and not out.with_name("x.mcap.parts").exists()


def test_a_recordings_stored_description_is_read_as_it_is(params_file):
    """An unknown key in a recording's stored [rig.*] / [cameras] copy does not block extract."""
    from types import SimpleNamespace

    params = load_params(params_file)
    stored = copy.deepcopy(params)
    stored["rig"]["markers"]["sizes"] = 0.01  # ignored when that recording was made
    stored["cameras"]["reference_markers"]["colour"] = "red"
    index = SimpleNamespace(metadata={"softik.recording": {"params": stored}})
    mode, _, settings, _ = settings_from_params(params, index)
    assert mode == "markers" and settings.finger_sizes
    with pytest.raises(ConfigError, match=r"\[rig.markers\] has unknown keys \['sizes'\]"):
        settings_from_params(stored)  # the same typo in the params file is refused
