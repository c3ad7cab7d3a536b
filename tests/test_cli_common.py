"""The CLI helpers several commands share: their options' help and the line a stage ends with."""

from __future__ import annotations

import pytest

from pipeline.cli import _common, run


def _help(capsys, *command: str) -> str:
    """The help text of ``softik COMMAND``, white space folded."""
    assert run([*command, "--help"]) == 0
    return " ".join(capsys.readouterr().out.split())


@pytest.mark.parametrize(
    "command", [("record",), ("extract",), ("validate",), ("evaluate",), ("demo", "strike")]
)
def test_every_command_with_a_progress_bar_offers_quiet(capsys, command):
    """record, extract, validate, evaluate and demo strike all take --quiet, 'No progress bar.'"""
    assert "--quiet No progress bar." in _help(capsys, *command)


def test_scheduler_help_names_the_work_each_command_sends_to_the_cluster(capsys):
    """extract runs itself on the cluster, validate its folds; both name the default and '' = local."""
    tail = "on the Dask cluster at tcp://HOST:PORT (default: [compute] scheduler; '' = local)."
    assert f"--scheduler <str> Run {tail}" in _help(capsys, "extract")
    assert f"--scheduler <str> Run the folds {tail}" in _help(capsys, "validate")


def test_record_and_snapshot_share_the_rig_seed_option(capsys):
    """--seed means the rig instance (robot and sensor noise) in record and rig snapshot."""
    text = "--seed <int> Rig instance: robot perturbation and sensor noise."
    assert text in _help(capsys, "record") and text in _help(capsys, "rig", "snapshot")


def test_a_stage_with_nothing_to_do_says_its_output_is_up_to_date(capsys):
    """Up to date: 'OUT is up to date (DETAIL)'; otherwise the stage's own line, as given."""
    _common.echo_outcome("models/a.npz", True, "3 regions", "wrote models/a.npz: 3 regions")
    _common.echo_outcome("models/a.npz", False, "3 regions", "wrote models/a.npz: 3 regions")
    assert capsys.readouterr().out.splitlines() == [
        "models/a.npz is up to date (3 regions)",
        "wrote models/a.npz: 3 regions",
    ]
