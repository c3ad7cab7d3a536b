"""The Params object: the file read once, its tables kept as given, each stage's config typed."""

from __future__ import annotations

import os
import pickle
import re

import pytest

from pipeline.config import Params, load, load_params, params_hash
from pipeline.config.evaluate import INSTANCE_SPREADS, scaled_instance
from pipeline.config.record import PARAM_TABLES
from pipeline.config.rig import RigConfig
from pipeline.config.rig_cameras import CameraConfig
from pipeline.errors import ConfigError
from tests.conftest import REPO


def test_the_tables_are_the_file_as_given_and_hash_as_before(params_file):
    """Every table of a loaded Params equals the parsed file and hashes as it did as a dict."""
    raw, params = load_params(params_file), load(params_file)
    assert params.tables() == raw and params.source == str(params_file)
    for name in raw:
        assert params_hash(params.table(name)) == params_hash(raw[name])
    assert params.table("evaluate.gap") == raw["evaluate"]["gap"]
    assert params.table("no.such") == {}


def test_a_caller_cannot_change_what_another_sees(params_file):
    """table() hands out copies; replace() and only() give new objects and leave this one."""
    params = load(params_file)
    params.table("record")["grid"] = 99
    params.tables()["rig"]["instance"]["seed"] = -1
    assert params.record_config().grid != 99 and params.rig.gap.seed != -1
    one = params.replace("cameras", count=1)
    assert (params.cameras.count, one.cameras.count) == (2, 1)
    assert sorted(params.only(PARAM_TABLES).tables()) == sorted(PARAM_TABLES)
    with pytest.raises(AttributeError):
        params.text = "{}"  # type: ignore[misc]


def test_typed_configs_are_parsed_once_and_kept(params_file):
    """rig and cameras are parsed on first use, then the same objects every time."""
    params = load(params_file)
    assert isinstance(params.rig, RigConfig) and params.rig is params.rig
    assert isinstance(params.cameras, CameraConfig) and params.cameras is params.cameras
    assert params.rig.spec.motors.count == len(params.table("rig.tendons")["offsets"])


def test_params_pickle_to_the_same_tables_without_their_parsed_configs(params_file):
    """A pickled Params (the gap sweep sends one to each worker) is equal and parses again."""
    params = load(params_file)
    _ = params.rig
    back = pickle.loads(pickle.dumps(params))
    assert back == params and "rig" not in vars(back)
    assert back.rig.gap.seed == params.rig.gap.seed


def test_a_bad_table_is_refused_when_its_config_is_asked_for(params_file):
    """Params.of keeps tables made in code; the reader refuses a bad one in one line."""
    tables = load_params(params_file)
    tables["record"]["misspelt"] = 1
    params = Params.of(tables)
    assert params.rig.spec is not None  # other tables still parse
    with pytest.raises(ConfigError, match=r"\[record\] has unknown keys \['misspelt'\]") as e:
        params.record_config()
    assert "\n" not in str(e.value)


def test_a_gap_scale_is_a_new_params_whose_tables_record_the_scaled_instance(params_file):
    """scaled_instance multiplies the half-ranges in the tables each stage records."""
    params = load(params_file)
    scaled = scaled_instance(params, 2.0, params.gap)
    inst, got = params.table("rig.instance"), scaled.table("rig.instance")
    assert all(got[k] == pytest.approx(2 * inst[k]) for k in INSTANCE_SPREADS)
    assert scaled.rig.gap.stiffness == pytest.approx(2 * params.rig.gap.stiffness)
    assert params.table("rig.instance") == inst  # the original is untouched


def test_a_gap_scale_of_parameters_made_in_code_without_a_spread_is_one_error_line(params_file):
    """scaled_instance on a Params.of lacking a required [rig.instance] half-range raises the
    ConfigError naming the key, not a KeyError."""
    tables = load_params(params_file)
    del tables["rig"]["instance"]["offset_spread"]
    params = Params.of(tables)
    with pytest.raises(ConfigError, match="offset_spread") as e:
        scaled_instance(params, 2.0, params.gap)
    assert "\n" not in str(e.value)


def test_the_example_in_docs_params_runs():
    """The code block of docs/params.md's 'From code' runs as written, from the checkout."""
    text = (REPO / "docs" / "params.md").read_text(encoding="utf-8")
    block = re.search(r"From code .*?```python\n(.*?)```", text, re.S)
    assert block is not None
    here = os.getcwd()
    os.chdir(REPO)
    try:
        exec(compile(block.group(1), "docs/params.md", "exec"), {})
    finally:
        os.chdir(here)


def test_the_virtual_board_runs_at_the_declared_default_when_serial_virtual_is_silent(params_file):
    """Without [serial.virtual] keys the emulated board takes the declared defaults (no second
    default in the code that starts it)."""
    from pipeline.config import default

    tables = load_params(params_file)
    tables["serial"].pop("virtual", None)
    line = Params.of(tables).virtual_line
    assert line.time_scale == default("serial.virtual", "time_scale")
    assert line.boot_delay == default("serial.virtual", "boot_delay")
    shipped = load(params_file).virtual_line
    assert shipped.time_scale == load_params(params_file)["serial"]["virtual"]["time_scale"]
