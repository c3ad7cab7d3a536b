"""The adaptive plan: where it places samples, its one-line refusals, and its kill-and-resume."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from recording_rig import record_and_kill

from pipeline.cli import run
from pipeline.config import load_params
from pipeline.config.params import Params
from pipeline.config.record import record_from_table, sweep_box
from pipeline.errors import ConfigError
from pipeline.models.fit import FitData
from pipeline.record import record
from pipeline.record.adaptive import cv_errors, place
from pipeline.record.plan import build_plan, next_plan, round_sizes
from pipeline.recording import read_metadata
from pipeline.recording.index import index_recording

LO, HI = np.array([0, 0]), np.array([800, 800])


def _data(alpha: np.ndarray) -> FitData:
    """Two markers: a plane, plus a sharp bump around α = (700, 700) on the second one [m]."""
    z = alpha / 800.0
    bump = 0.02 * np.exp(-((z - 0.875) ** 2).sum(axis=1) / 0.01)
    shapes = np.column_stack(
        [0.01 * z[:, 0], 0.01 * z[:, 1], 0.1 + 0 * z[:, 0], 0.01 * z[:, 0], bump, 0.2 + bump]
    )
    s0 = shapes[np.argmin(np.abs(alpha).sum(axis=1))]
    return FitData(
        alpha.astype(float), shapes, s0, LO.astype(float), HI.astype(float), np.array([0, 1])
    )


def test_placement_goes_where_the_cross_validated_error_is_high():
    """Most new samples land in the quarter of the box where the shape bends, not spread evenly."""
    first = build_plan(LO, HI, 0, 0, 0, "adaptive", 80, 40).alpha
    data = _data(first)
    err = cv_errors(data, 0)
    hot = (first >= 600).all(axis=1)
    assert np.nanmean(err[hot]) > 3 * np.nanmean(err[~hot])
    new = place(data, LO, HI, 20, 0, 1)
    assert ((new >= 500).all(axis=1)).sum() >= 10  # a uniform share would be 20 * 0.14 ≈ 3


def test_placement_is_deterministic_inside_the_box_and_never_repeats_a_sample():
    """The same samples give the same picks; picks are whole steps in the box, all new."""
    first = build_plan(LO, HI, 0, 0, 3, "adaptive", 60, 30).alpha
    a, b = place(_data(first), LO, HI, 30, 3, 1), place(_data(first), LO, HI, 30, 3, 1)
    assert a.dtype == np.int64 and np.array_equal(a, b)
    assert np.all(a >= LO) and np.all(a <= HI)
    both = np.concatenate([first, a])
    assert len(np.unique(both, axis=0)) == len(both)
    assert not np.array_equal(a, place(_data(first), LO, HI, 30, 3, 2))  # each round its own


def test_the_plan_grows_round_by_round_then_takes_the_shared_random_samples():
    """First batch, rounds of the rest of the budget, then the random samples a grid plan of that seed has."""
    assert round_sizes(50, 20, 2) == (15, 15) and round_sizes(51, 20, 2) == (16, 15)
    assert round_sizes(20, 20, 2) == () and round_sizes(22, 20, 5) == (1, 1)
    plan = build_plan(LO, HI, 0, 4, 1, "adaptive", 50, 20)
    sizes = []
    while (nxt := next_plan(plan, LO, HI, 4, 2, lambda n, a=plan.alpha: _data(a[:n]))) is not None:
        sizes.append(len(nxt) - len(plan))
        plan = nxt
    assert sizes == [15, 15, 4] and len(plan) == 54 and plan.design == 50
    assert plan.split == ("grid",) * 50 + ("random",) * 4
    assert np.array_equal(plan.alpha[-4:], build_plan(LO, HI, 3, 4, 1).alpha[-4:])


@pytest.mark.parametrize(
    ("table", "message"),
    [
        (
            {"plan": "adaptive", "budget": 50, "first_batch": 80},
            "[record] budget = 50 is smaller than its first_batch = 80",
        ),
        (
            {"plan": "adaptive"},
            '[record] budget must be a whole number >= 1 with plan = "adaptive"',
        ),
        (
            {"plan": "sobol", "budget": 8, "first_batch": 4},
            'first_batch is used by plan = "adaptive" only',
        ),
    ],
)
def test_bad_adaptive_settings_are_refused_naming_the_keys(table, message):
    """A budget below its first batch, no budget, or a first batch on another plan raise ConfigError."""
    with pytest.raises(ConfigError) as e:
        record_from_table(table)
    assert message in str(e.value)


def test_a_first_batch_too_small_to_cross_validate_is_refused():
    """Fewer first-batch samples than the cross-validation needs is one line naming the minimum."""
    with pytest.raises(ConfigError, match="needs \\[record\\] first_batch >= 5"):
        build_plan(LO, HI, 0, 0, 0, "adaptive", 20, 3)


def test_cli_refuses_a_budget_below_its_first_batch_with_one_line(params_file, tmp_path, capsys):
    """`softik record` with budget 50 < first_batch 80 exits 1 with one line naming both, writing nothing."""
    text = params_file.read_text()
    bad = tmp_path / "bad.toml"
    extra = '\nplan_seed = 0\nplan = "adaptive"\nbudget = 50\nfirst_batch = 80\n'
    bad.write_text(text.replace("\nplan_seed = 0\n", extra, 1))
    out = tmp_path / "x.mcap"
    assert run(["--params", str(bad), "record", "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "budget = 50" in err[0] and "first_batch = 80" in err[0], err
    assert not out.exists() and not out.with_name(out.name + ".parts").exists()


ADAPTIVE = {"plan": "adaptive", "budget": 10, "first_batch": 7, "rounds": 1, "random": 1}
"""7 Sobol samples, one placement of 3, one random sample: 11 samples on the virtual rig."""

_KILL_SCRIPT = """
import time
from pipeline.config import load_params
from pipeline.config.params import Params
from pipeline.record import record
import pipeline.record.segments as seg
write = seg.Parts.write
def slow_write(self, *a, **k):
    write(self, *a, **k)
    time.sleep(0.3)  # widen the window so the kill lands inside the placed round
seg.Parts.write = slow_write
p = load_params({params!r})
p["record"].update({plan!r})
p["compute"]["workers"] = 1
record(Params.of(p), {out!r}, cameras=2)
"""


def _adaptive_params(params_file: Path) -> dict:
    p = load_params(params_file)
    p["record"].update(ADAPTIVE)
    p["compute"]["workers"] = 1
    return p


@pytest.fixture(scope="module")
def whole_adaptive(params_file, tmp_path_factory):
    """One uninterrupted adaptive recording of ADAPTIVE (11 samples), recorded with its
    progress bars, and what they drew on stderr."""
    import contextlib
    import io

    err = io.StringIO()
    out = tmp_path_factory.mktemp("adaptive") / "whole.mcap"
    with contextlib.redirect_stderr(err):
        whole = record(Params.of(_adaptive_params(params_file)), out, cameras=2, quiet=False)
    return whole, err.getvalue()


def test_an_adaptive_recording_shows_its_placement_between_rounds(whole_adaptive):
    """Between rounds the bar shows 'placing' as the 7 samples so far are extracted, then the
    recording goes on to all 11."""
    _, err = whole_adaptive
    assert "placing" in err and "7/7" in err and "11/11" in err


def test_adaptive_recording_killed_inside_a_round_resumes_to_the_uninterrupted_file(
    params_file, tmp_path, whole_adaptive
):
    """SIGKILL after the first placed sample; the resumed run re-derives the placement from the
    segments' camera data and ends byte-identical to an uninterrupted recording."""
    params = _adaptive_params(params_file)
    whole = whole_adaptive[0]
    assert whole.samples == 11 and whole.recorded == 11
    meta = read_metadata(whole.out)["plan"]
    assert meta["kind"] == "adaptive" and meta["first_batch"] == 7 and meta["budget"] == 10
    samples = index_recording(whole.out).samples
    assert [s.split for s in samples] == ["grid"] * 10 + ["random"]
    rec, motors = params["record"], params["rig"]["motors"]
    lo, hi = sweep_box(motors["min_steps"], motors["max_steps"], rec["sweep_min"], (), rec["home"])
    first = build_plan(lo, hi, 0, 1, 0, "adaptive", 10, 7)
    assert [list(s.alpha) for s in samples[:7]] == first.alpha.tolist()

    out = tmp_path / "killed.mcap"
    script = _KILL_SCRIPT.format(params=str(params_file), out=str(out), plan=ADAPTIVE)
    kept = record_and_kill(script, out, 8)
    parts = out.with_name(out.name + ".parts")
    assert 8 <= kept < 11 and not out.exists()
    r = record(Params.of(_adaptive_params(params_file)), out, cameras=2, quiet=True)
    assert r.resumed == kept and r.recorded == 11 - kept
    assert out.read_bytes() == whole.out.read_bytes()
    assert not parts.exists()
