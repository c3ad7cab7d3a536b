"""Sampling plans: the Sobol plan's points, and the one-line refusals of bad ``[record]`` plans."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import qmc

from pipeline.cli import run
from pipeline.config.record import record_from_table
from pipeline.errors import ConfigError
from pipeline.record.plan import build_plan

LO, HI = np.array([0, -300, 50]), np.array([800, 300, 650])


def _sobol(budget: int, seed: int, random: int = 0):
    return build_plan(LO, HI, 19, random, seed, "sobol", budget)


@pytest.mark.parametrize("budget", [1, 37, 64, 100])
def test_sobol_points_are_whole_steps_inside_the_box(budget):
    """Every design sample of a Sobol plan is an int64 step count within [sweep_min, sweep_max]."""
    plan = _sobol(budget, 3)
    a = plan.alpha
    assert a.dtype == np.int64 and a.shape == (budget, 3) and len(plan) == budget
    assert np.all(a >= LO) and np.all(a <= HI)
    assert plan.split == ("grid",) * budget and plan.kind == "sobol" and plan.budget == budget


def test_sobol_plan_is_deterministic_for_a_seed_and_differs_across_seeds():
    """The same seed gives the same positions; another seed scrambles differently."""
    assert np.array_equal(_sobol(50, 7).alpha, _sobol(50, 7).alpha)
    assert _sobol(50, 7).sha256() == _sobol(50, 7).sha256()
    assert not np.array_equal(_sobol(50, 7).alpha, _sobol(50, 8).alpha)
    assert _sobol(50, 7).sha256() != _sobol(50, 8).sha256()


@pytest.mark.parametrize("budget", [48, 64, 100])
def test_sobol_plan_fills_the_box_more_evenly_than_uniform_random(budget):
    """Centred L2 discrepancy of the Sobol points is below that of every one of 20 uniform draws."""
    unit = lambda a: (a - LO + 0.5) / (HI - LO + 1)  # noqa: E731 (whole steps back to cell centres)
    sobol = qmc.discrepancy(unit(_sobol(budget, 0).alpha))
    rng = np.random.default_rng(11)
    uniform = [qmc.discrepancy(unit(rng.integers(LO, HI + 1, size=(budget, 3)))) for _ in range(20)]
    assert sobol < min(uniform), (sobol, min(uniform))


def test_validation_samples_are_the_grid_plans_own():
    """The random samples after the Sobol points are the ones a grid plan of the same seed appends."""
    grid = build_plan(LO, HI, 3, 6, 5)
    sobol = _sobol(20, 5, random=6)
    assert sobol.split[-6:] == ("random",) * 6 and sobol.split[:20] == ("grid",) * 20
    assert np.array_equal(sobol.alpha[-6:], grid.alpha[-6:])


def test_grid_plan_config_records_no_plan_keys():
    """The default grid plan's [record] summary is the one written before Sobol plans existed."""
    d = record_from_table({}).as_dict()
    assert "plan" not in d and "budget" not in d
    s = record_from_table({"plan": "sobol", "budget": 32}).as_dict()
    assert s["plan"] == "sobol" and s["budget"] == 32


@pytest.mark.parametrize(
    ("table", "message"),
    [
        (
            {"plan": "latin"},
            "[record] plan must be one of ['grid', 'sobol', 'adaptive'], got 'latin'",
        ),
        (
            {"plan": "sobol"},
            '[record] budget must be a whole number >= 1 with plan = "sobol", got None',
        ),
        ({"plan": "sobol", "budget": 0}, "got 0"),
        ({"plan": "sobol", "budget": 12.5}, "got 12.5"),
        ({"budget": 64}, '[record] budget is used by plan = "sobol" or "adaptive" only'),
    ],
)
def test_bad_plan_settings_are_refused_naming_the_key(table, message):
    """An unknown plan, a missing or non-positive budget, or a budget on a grid raise ConfigError."""
    with pytest.raises(ConfigError) as e:
        record_from_table(table)
    assert message in str(e.value)


def test_cli_refuses_an_unknown_plan_with_one_line(params_file, tmp_path, capsys):
    """`softik record` with plan = "latin" exits 1 with one line naming the key and writes nothing."""
    text = params_file.read_text()
    assert "\nplan_seed = 0\n" in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("\nplan_seed = 0\n", '\nplan_seed = 0\nplan = "latin"\n', 1))
    out = tmp_path / "x.mcap"
    assert run(["--params", str(bad), "record", "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "error: [record] plan = \"latin\": expected one of ['grid', 'sobol', 'adaptive']"
    ]
    assert not out.exists() and not out.with_name(out.name + ".parts").exists()


@pytest.mark.parametrize("plan", [{}, {"plan": "sobol", "budget": 8}])
def test_rounds_on_a_grid_or_sobol_plan_is_refused_unless_it_is_the_default(plan):
    """rounds applies to plan = "adaptive" only: another value on a grid or Sobol plan is one
    ConfigError line naming the key, the value and the plan it needs; the default passes."""
    with pytest.raises(ConfigError) as e:
        record_from_table({**plan, "rounds": 3})
    kind = plan.get("plan", "grid")
    assert str(e.value) == (
        f'[record] rounds is used by plan = "adaptive" only, not "{kind}"; '
        'remove rounds = 3 or set plan = "adaptive"'
    )
    assert record_from_table({**plan, "rounds": 2}).rounds == 2  # the declared default
    assert record_from_table({"plan": "adaptive", "budget": 8, "rounds": 3}).rounds == 3


def test_cli_refuses_rounds_on_the_shipped_grid_plan_in_one_line(params_file, tmp_path, capsys):
    """`softik record` with rounds = 3 on the shipped grid plan exits 1 with one line, writing nothing."""
    text = params_file.read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("\nplan_seed = 0\n", "\nplan_seed = 0\nrounds = 3\n", 1))
    out = tmp_path / "x.mcap"
    assert run(["--params", str(bad), "record", "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        'error: [record] rounds is used by plan = "adaptive" only, not "grid"; '
        'remove rounds = 3 or set plan = "adaptive"'
    ]
    assert not out.exists() and not out.with_name(out.name + ".parts").exists()


@pytest.mark.parametrize("name", ["params.toml", "params-three.toml"])
def test_the_shipped_record_tables_are_valid_plans(name):
    """The shipped files' [record] tables (grid and Sobol plans) build their RecordConfig."""
    from pipeline.config.params import load
    from tests.conftest import REPO

    cfg = load(REPO / name).record_config()
    assert cfg.plan in ("grid", "sobol") and cfg.first_batch is None
