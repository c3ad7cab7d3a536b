"""extract under faults: --out naming the recording, concurrent runs, damaged tables, pool errors."""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from test_extract_stage import recording  # noqa: F401  (the small synthetic recording)

from pipeline.compute import map_tasks
from pipeline.errors import OutputError, TableError
from pipeline.extract.stage import run_extract
from pipeline.outputs import claim
from pipeline.table import read_table


def test_extract_refuses_to_write_over_its_recording(recording, tmp_path):  # noqa: F811
    """extract REC --out REC is refused in one line and the recording is unchanged."""
    path, _, settings, *_ = recording
    copy = tmp_path / "rec.mcap"
    copy.write_bytes(path.read_bytes())
    with pytest.raises(OutputError, match="does not replace it"):
        run_extract(copy, copy, settings, {"k": 1}, workers=1)
    assert copy.read_bytes() == path.read_bytes()


def test_a_second_extract_into_the_same_out_is_refused(recording, tmp_path):  # noqa: F811
    """Two extracts into one --out: the second is refused naming the first, not a silent mix."""
    path, _, settings, *_ = recording
    out = tmp_path / "t.parquet"
    with claim(out, "extract"), pytest.raises(OutputError, match="being written by softik extract"):
        run_extract(path, out, settings, {"k": 1}, workers=1)


def test_a_damaged_data_page_is_not_up_to_date(recording, tmp_path):  # noqa: F811
    """A table whose data page is damaged fails its page CRC, so extract re-creates it."""
    path, _, settings, *_ = recording
    out = tmp_path / "t.parquet"
    run_extract(path, out, settings, {"k": 1}, workers=1)
    good = out.read_bytes()
    buf = bytearray(good)
    buf[60] ^= 0x10  # inside the first column chunk's data page
    out.write_bytes(bytes(buf))
    with pytest.raises(TableError):
        read_table(out)
    assert not run_extract(path, out, settings, {"k": 1}, workers=1).up_to_date
    assert out.read_bytes() == good


def _fails_on_two(x: int) -> int:
    if x == 2:
        raise TableError("task two failed")
    time.sleep(0.05)
    return x


def test_map_tasks_with_workers_reports_the_workers_error():
    """With two workers, the first failed task's own error comes back, not CancelledError."""
    with pytest.raises(TableError, match="task two failed"):
        map_tasks(_fails_on_two, list(range(12)), workers=2)


def test_pool_workers_die_with_a_sigkilled_parent(tmp_path):
    """SIGKILL of a stage running map_tasks leaves no worker process behind."""
    script = textwrap.dedent(f"""
        import os, time
        from pipeline.compute import map_tasks
        def task(i):
            open({str(tmp_path)!r} + f"/w{{os.getpid()}}", "w").close()
            time.sleep(60)
        if __name__ == "__main__":
            map_tasks(task, list(range(4)), workers=2)
    """)
    (tmp_path / "stage.py").write_text(script)
    proc = subprocess.Popen([sys.executable, str(tmp_path / "stage.py")], cwd=tmp_path)
    deadline = time.monotonic() + 60
    while len(list(tmp_path.glob("w*"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.1)
    workers = [int(p.name[1:]) for p in tmp_path.glob("w*")]
    assert len(workers) == 2
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 10
    alive = workers
    while alive and time.monotonic() < deadline:
        alive = [pid for pid in workers if _alive(pid)]
        time.sleep(0.1)
    assert alive == []


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        with open(f"/proc/{pid}/stat") as fh:  # a zombie waiting for its reaper is dead
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _chunk_index_offset_fields(data: bytes) -> list[int]:
    """Byte positions of every chunk index's ``chunk_start_offset`` in the summary section."""
    _, _, start, _, _ = struct.unpack("<BQQQI", data[-8 - 29 : -8])
    pos, found = start, []
    while pos < len(data) - 8 - 29:
        opcode, length = struct.unpack("<BQ", data[pos : pos + 9])
        if opcode == 0x08:  # Chunk Index: message_start_time, message_end_time, chunk_start_offset
            found.append(pos + 9 + 16)
        pos += 9 + length
    return found


@pytest.mark.parametrize("crc", ["kept", "zeroed"])
def test_a_damaged_summary_falls_back_to_the_data_section(recording, tmp_path, crc):  # noqa: F811
    """One flipped bit in a chunk index's offset: the same shapes as from the intact file, and a
    warning; caught by the summary CRC, or (CRC zeroed, "not available") by the chunk itself."""
    path, _, settings, *_ = recording
    good = tmp_path / "good.parquet"
    run_extract(path, good, settings, {"k": 1}, workers=1)
    data = bytearray(path.read_bytes())
    fields = _chunk_index_offset_fields(bytes(data))
    assert fields
    data[fields[0]] ^= 0x04
    if crc == "zeroed":
        data[-8 - 4 : -8] = b"\0\0\0\0"
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    out = tmp_path / "t.parquet"
    summary = run_extract(damaged, out, settings, {"k": 1}, workers=1)
    assert any("summary section is damaged" in w for w in summary.warnings)
    a, b = read_table(out), read_table(good)
    assert np.array_equal(a.shapes, b.shapes, equal_nan=True) and np.array_equal(a.alpha, b.alpha)
