"""The markers' ArUco dictionary is one parameter, [rig.markers] dictionary, read by the
renderer and by extract; the copies that used to sit in [cameras] and [extract.detect] are
refused in one line naming the new home."""

from __future__ import annotations

import copy
import re
import tomllib
from types import SimpleNamespace

import cv2
import pytest

from pipeline.cameras.aruco import ARUCO_DICTIONARIES, aruco_dictionary
from pipeline.cli import run
from pipeline.config import load_params
from pipeline.config.extract import settings_from_params
from pipeline.config.params import Params
from pipeline.errors import ConfigError
from pipeline.extract.detect import MarkerDetector
from pipeline.rig.camera_setup import load_cameras
from tests.conftest import REPO

BEFORE_THE_MOVE = REPO / "tests" / "data" / "params_fc50c3a.toml"
"""A params file written before the move: the dictionary in [rig.markers], [cameras] and
[extract.detect]."""


@pytest.fixture
def params(params_file):
    return copy.deepcopy(load_params(params_file))


def test_the_declared_dictionaries_are_the_ones_opencv_predefines():
    """Each accepted name builds an OpenCV dictionary, and every OpenCV dictionary has a name."""
    codes = {getattr(cv2.aruco, k) for k in dir(cv2.aruco) if k.startswith("DICT_")}
    built = {name: aruco_dictionary(name).markerSize for name in ARUCO_DICTIONARIES}
    assert {getattr(cv2.aruco, name) for name in built} == codes
    assert built["DICT_4X4_50"] == 4 and built["DICT_7X7_1000"] == 7


def test_the_renderer_and_extract_both_read_rig_markers_dictionary(params):
    """With [rig.markers] dictionary = DICT_5X5_50, the cameras draw 5x5 markers and extract's
    detector, built from the extraction settings, decodes the reference markers; a 4x4
    detector finds none of them."""
    params["rig"]["markers"]["dictionary"] = "DICT_5X5_50"
    camera = load_cameras(Params.of(params).replace("cameras", count=1).cameras)[0]
    assert camera.scene.dictionary == "DICT_5X5_50"
    color = camera.capture().color
    _, _, settings, _ = settings_from_params(params)
    assert settings.dictionary == "DICT_5X5_50"
    refs = frozenset(m.id for m in settings.references)
    seen = set(MarkerDetector(settings.detect, settings.dictionary)(color).ids.tolist())
    assert len(seen & refs) >= params["cameras"]["min_reference_markers"]
    assert not set(MarkerDetector(settings.detect, "DICT_4X4_50")(color).ids.tolist()) & refs


@pytest.mark.parametrize("table", ["cameras", "extract.detect"])
def test_a_dictionary_left_in_its_old_table_is_one_line_naming_its_new_home(
    params_file, tmp_path, table
):
    """``dictionary`` in [cameras] or [extract.detect] is refused: it moved to [rig.markers]."""
    text = params_file.read_text().replace(
        f"[{table}]\n", f'[{table}]\ndictionary = "DICT_4X4_50"\n', 1
    )
    bad = tmp_path / "params.toml"
    bad.write_text(text)
    want = f"[{table}] dictionary moved to [rig.markers] dictionary: delete it from [{table}]"
    with pytest.raises(ConfigError, match=f"^{re.escape(want)}"):
        load_params(bad)


def test_softik_refuses_a_params_file_from_before_the_move_in_one_line(tmp_path, capsys):
    """An old params file stops softik with exit 1 and one line saying where the key went."""
    out = tmp_path / "x.mcap"
    assert run(["--params", str(BEFORE_THE_MOVE), "record", "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "dictionary moved to [rig.markers] dictionary" in err[0], err
    assert not out.exists()


def test_an_unknown_dictionary_is_refused_at_load(params_file, tmp_path):
    """[rig.markers] dictionary must be an OpenCV name; the message lists them."""
    bad = tmp_path / "params.toml"
    bad.write_text(
        params_file.read_text().replace('dictionary = "DICT_4X4_50"', 'dictionary = "DICT_9X9_50"')
    )
    with pytest.raises(
        ConfigError,
        match=r'^\[rig.markers\] dictionary = "DICT_9X9_50": expected one of \[.*DICT_4X4_50',
    ):
        load_params(bad)


def test_a_recording_made_before_the_move_is_extracted_with_its_stored_dictionary(params):
    """A recording stores the params it was made with; one from before the move (a copy in
    [cameras] too) stays readable, and extract takes the dictionary from its [rig.markers]."""
    stored = tomllib.loads(BEFORE_THE_MOVE.read_text())
    assert stored["cameras"]["dictionary"] == "DICT_4X4_50"
    stored["rig"]["markers"]["dictionary"] = "DICT_6X6_250"
    index = SimpleNamespace(metadata={"params": {"params": stored}})
    _, _, settings, _ = settings_from_params(params, index)
    assert settings.dictionary == "DICT_6X6_250"
