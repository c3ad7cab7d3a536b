"""solve under bad goals: goal files of the wrong types or shapes, huge finite goals."""

from __future__ import annotations

import json

import numpy as np
import pytest
from faults import small_model

from pipeline.cli import run
from pipeline.errors import BadGoalError
from pipeline.export import export_bundle
from pipeline.runtime import IKBundle


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    """A small first-order tree bundle of two markers."""
    root = tmp_path_factory.mktemp("solve")
    export_bundle(small_model(root / "m.model.npz"), root / "b.npz")
    return root / "b.npz"


@pytest.mark.parametrize(
    "doc",
    [
        {"goal": ["abc", 0, 0, 0, 0, 0]},
        {"goal": 5},
        {"goal": [True, 0, 0, 0, 0, 0]},
        {"markers": [[0.0, 0.0, 0.1]]},
        {"markers": {"tip": [0.0, 0.0, 0.1]}},
        {"markers": {"1": [0.0, 0.1]}},
        {"markers": {"1": "here"}},
        {"goal": [0, 0, 0, 0, 0, 0], "weights": "all"},
    ],
)
def test_a_goal_file_of_the_wrong_shape_is_one_line(bundle, tmp_path, capsys, doc):
    """A goal file with wrong types or shapes gives one error line and exit 1, never a traceback."""
    path = tmp_path / "goal.json"
    path.write_text(json.dumps(doc))
    assert run(["solve", str(bundle), "--goal", str(path)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1


def test_a_huge_finite_goal_is_refused_alike_by_the_cli_the_api_and_the_batch(bundle, capsys):
    """1e300 is a BadGoalError for solve, solve_tip and solve_batch alike, naming the ±10 m bound."""
    ik = IKBundle.load(bundle)
    assert run(["solve", str(bundle), "--tip", "1e300,0,0"]) == 1
    assert "beyond ±10 m" in capsys.readouterr().err
    with pytest.raises(BadGoalError, match="beyond ±10 m"):
        ik.solve_tip([1e300, 0.0, 0.0])
    goal = np.array([0.0, 0.0, 0.1, 1e300, 0.0, 0.1])
    with pytest.raises(BadGoalError, match="beyond ±10 m"):
        ik.solve(goal)
    with pytest.raises(BadGoalError, match="beyond ±10 m"):
        ik.solve_batch(np.stack([goal, goal]))


def test_a_far_but_finite_goal_is_still_answered(bundle):
    """A goal a metre away is unreachable, not refused: the closest shape comes back."""
    ik = IKBundle.load(bundle)
    result = ik.solve_tip([1.0, 1.0, 1.0])
    assert np.all(np.isfinite(result.alpha))
