"""Every stage's params table refuses a misspelt key with the same one-line error."""

from __future__ import annotations

import copy
from dataclasses import dataclass

import pytest

from pipeline.cli import run
from pipeline.errors import ConfigError
from pipeline.evaluate.config import evaluate_config
from pipeline.export import export_bundle
from pipeline.extract.config import settings_from_params
from pipeline.models.artifact import config_from_params
from pipeline.params import check_keys, from_table, load_params
from pipeline.record.config import RecordConfig
from pipeline.record.rig import board_config
from pipeline.rig.camera_setup import load_noise


def _with(params: dict, dotted: str, key: str, value: object) -> dict:
    """A copy of ``params`` with ``key = value`` added to the table ``dotted``."""
    p = copy.deepcopy(params)
    node = p
    for name in dotted.split("."):
        node = node.setdefault(name, {})
    node[key] = value
    return p


# table, a key it knows, how the stage builds its config from the whole params
STAGES = {
    "record": ("grid", lambda p: RecordConfig.from_table(p["record"])),
    "extract.detect": ("refine_window", lambda p: settings_from_params(p)),
    "extract.registration": ("min_markers", lambda p: settings_from_params(p)),
    "fit": ("ridge", lambda p: config_from_params(p["fit"])),
    "export": ("reach_tolerance_mm", lambda p: export_bundle("none.json", "x.npz", p["export"])),
    "serial": ("max_speed", board_config),
    "cameras.noise": ("read_noise", load_noise),
    "evaluate": ("targets", lambda p: evaluate_config(p["evaluate"])),
}


@pytest.mark.parametrize("table", sorted(STAGES))
def test_a_misspelt_key_is_named_with_its_table_and_the_known_keys(params_file, table):
    """One line: the unknown key, the table it is in, and the keys that table knows."""
    known, build = STAGES[table]
    params = _with(load_params(params_file), table, "gird", 3)
    with pytest.raises(ConfigError) as e:
        build(params)
    message = str(e.value)
    assert message.startswith(f"[{table}] has unknown keys ['gird']; known: [")
    assert f"'{known}'" in message and "\n" not in message


def test_the_checkout_params_have_no_unknown_keys(params_file):
    """The shipped params.toml passes every stage's key check (the misspelt-key test's control)."""
    params = load_params(params_file)
    for table in ("record", "extract.detect", "fit", "serial", "cameras.noise", "evaluate"):
        STAGES[table][1](params)


def test_serial_sub_tables_are_the_backends_and_not_unknown_keys(params_file):
    """[serial.virtual] and the like pass the [serial] key check and reach the board config."""
    params = _with(load_params(params_file), "serial.virtual", "time_scale", 10.0)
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


def test_cli_names_a_misspelt_record_key_in_one_line(params_file, tmp_path, capsys):
    """softik record with [record] gird exits 1 with one error line and writes nothing."""
    text = params_file.read_text()
    assert "\n[record]\n" in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("\n[record]\n", "\n[record]\ngird = 3\n", 1))
    out = tmp_path / "x.mcap"
    assert run(["--params", str(bad), "record", "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: [record] has unknown keys ['gird']; known:")
    assert not out.exists() and not out.with_name("x.mcap.parts").exists()
