"""What a frozen config carries to record cannot be changed, and records the same bytes."""

from __future__ import annotations

import copy
import json
import pickle

import pytest

from pipeline.config import load, params_hash
from pipeline.config.frozen import ReadOnlyDict, frozen, thawed


def test_a_frozen_value_writes_the_same_json_as_the_original():
    """Integer keys keep their numeric order (10 after 2) and tuples write as lists."""
    original = {"rig": {"markers": {10: 0.01, 2: 0.008}}, "refs": [[1, [0.0, 0.5]]], "t": (1, 2)}
    value = frozen(original)
    assert json.dumps(value, sort_keys=True) == json.dumps(original, sort_keys=True)
    assert params_hash(value) == params_hash(original)
    assert thawed(value) == {**original, "t": [1, 2]}


def test_a_frozen_value_refuses_every_change_and_thaws_to_a_fresh_copy():
    """Setting, deleting, popping or updating a key raises; a thawed copy is a plain dict."""
    value = frozen({"a": {"b": [1]}})
    for change in (
        lambda: value.__setitem__("a", 1),
        lambda: value["a"].__delitem__("b"),
        lambda: value.pop("a"),
        lambda: value.update(c=1),
        lambda: value.setdefault("c", 1),
        lambda: value.clear(),
    ):
        with pytest.raises(TypeError, match="read-only"):
            change()
    assert value["a"]["b"] == (1,)
    copy_ = thawed(value)
    copy_["a"]["b"].append(2)
    assert type(copy_) is dict and value["a"]["b"] == (1,)


def test_a_frozen_value_pickles_and_copies_as_itself():
    """Extract's settings go to worker processes: a ReadOnlyDict survives pickle and deepcopy."""
    value = frozen({3: 0.008, 1: 0.008})
    for again in (pickle.loads(pickle.dumps(value)), copy.deepcopy(value), copy.copy(value)):
        assert type(again) is ReadOnlyDict and again == value and list(again) == [3, 1]


def test_the_configs_that_record_params_hand_out_copies(params_file):
    """ExtractConfig's params, BoardConfig's sub-tables and extract's marker sizes cannot be
    changed through the config; their copies can, without effect."""
    params = load(params_file)
    config = params.extract_config()
    with pytest.raises(TypeError):
        config.recorded["extract"]["batch"] = 1  # type: ignore[index]
    with pytest.raises(TypeError):
        config.settings.finger_sizes[0] = 1.0  # type: ignore[index]
    mine = config.params
    mine["extract"]["batch"] = -1
    assert config.params["extract"]["batch"] == params.table("extract")["batch"]
    assert params_hash(config.params) == params_hash(config.recorded)
    board = params.board
    board.extra.setdefault("virtual", {})["time_scale"] = -1.0
    assert board.extra.get("virtual", {}).get("time_scale") != -1.0
