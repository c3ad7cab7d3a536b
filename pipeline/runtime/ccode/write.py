"""Write a bundle's C solver into a folder: both files or neither, never over someone else's file.

``softik_ik.h`` and ``softik_ik.c`` are written only over files that softik generated (their
first line is the generator's), so a hand-written file of that name, or a sketch's own code,
is never replaced: :class:`~pipeline.errors.CSolverError` names it instead. Each file is
written to a temporary file beside it and moved into place (``os.replace``); a crash between
the two moves can leave a new ``.c`` beside an old ``.h``, and that pair then refuses to
compile (the ``SOFTIK_SOURCE_ID`` check in the ``.c``), so a mixed pair is never built.
Writing the same export again changes nothing.

Standard library only.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from pipeline._io import atomic_write_text
from pipeline.errors import CSolverError
from pipeline.runtime.ccode.generate import HEADER, SOURCE, CSource, c_solver_source

__all__ = ["CWriteResult", "write_c_solver"]


@dataclass(frozen=True)
class CWriteResult:
    """What :func:`write_c_solver` did.

    Attributes:
        folder: The output folder.
        up_to_date: True when both files already held this export and nothing was written.
        source: The generated files.
    """

    folder: Path
    up_to_date: bool
    source: CSource


def _ours(path: Path, expected_first_line: str) -> bool:
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.readline().rstrip("\n") == expected_first_line
    except (OSError, UnicodeDecodeError):
        return False


def write_c_solver(bundle: str | os.PathLike[str], folder: str | os.PathLike[str]) -> CWriteResult:
    """Generate the C solver of ``bundle`` and write ``softik_ik.h``/``.c`` into ``folder``.

    Raises:
        CSolverError: The bundle cannot be exported to C, ``folder`` is a file, or one of
            the two files exists and was not written by softik.
        BundleError: The bundle is missing or tampered.
    """
    src = c_solver_source(bundle)
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise CSolverError(f"--c {out}: is a file, not a folder; give a folder for the C solver")
    texts = {HEADER: src.header, SOURCE: src.source}
    current = 0
    for name, text in texts.items():
        path = out / name
        if not path.exists():
            continue
        if not _ours(path, text.splitlines()[0]):
            raise CSolverError(
                f"{path} exists and was not written by softik export; move it away or choose "
                "another --c folder"
            )
        current += path.read_text(encoding="utf-8") == text
    if current == len(texts):
        return CWriteResult(out, True, src)
    try:
        for name in (SOURCE, HEADER):
            atomic_write_text(out / name, texts[name])
    except OSError as e:
        raise CSolverError(f"cannot write the C solver into {out}: {e.strerror}") from e
    return CWriteResult(out, False, src)
