"""The shared progress bar: resumed tasks, quiet runs, and the record stage drawing on stderr."""

from __future__ import annotations

from recording_rig import tiny_params, tiny_rig
from rich.progress import Progress

from pipeline._progress import Bar, progress_bar
from pipeline.config import load_params
from pipeline.config.params import Params
from pipeline.record import record


def test_a_resumed_task_starts_at_the_work_already_done():
    """A task created with done=4 of 11 stands at 4, and each advance adds one."""
    with Progress(disable=True) as progress:
        advance = Bar(progress).task("recording", 11, done=4)
        (task,) = progress.tasks
        assert (task.completed, task.total) == (4, 11)
        advance()
        assert task.completed == 5


def test_a_counter_sets_how_far_its_task_has_come():
    """A counter's (done, total) calls set the task's completed count and total."""
    with Progress(disable=True) as progress:
        set_done = Bar(progress).counter("extract")
        set_done(3, 8)
        (task,) = progress.tasks
        assert (task.completed, task.total) == (3, 8)


def test_a_quiet_bar_prints_nothing(capsys):
    """With quiet, tasks and counters are no-ops and nothing reaches stdout or stderr."""
    with progress_bar(True) as bar:
        bar.task("recording", 3, done=1)()
        bar.counter("extract", 3)(2, 3)
    assert capsys.readouterr() == ("", "")


def test_record_draws_its_bars_on_stderr_unless_quiet(params_file, tmp_path, capsys):
    """record shows 'recording' and 'merging' on stderr, never on stdout; quiet shows nothing."""
    params = tiny_params(load_params(params_file), grid=2, random=0)
    record(Params.of(params), tmp_path / "shown.mcap", quiet=False, rig_factory=tiny_rig)
    out, err = capsys.readouterr()
    assert out == "" and "recording" in err and "merging" in err and "4/4" in err
    record(Params.of(params), tmp_path / "quiet.mcap", quiet=True, rig_factory=tiny_rig)
    assert capsys.readouterr() == ("", "")
