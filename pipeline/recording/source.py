"""Where a recording is read from: a local path, or any fsspec URL (``file://``, ``s3://``, ...).

On a cluster every worker opens the recording itself and seeks to its own chunks, so the
recording must be reachable under the same name from every machine: a path on a shared
filesystem, or a URL that fsspec understands (``s3://`` needs ``s3fs``, ``gs://`` needs
``gcsfs``). Plain paths need nothing beyond the standard library; URLs need ``fsspec``
(``pip install 'softik[cluster]'``). Every failure to find or read the file is a
:class:`~pipeline.errors.RecordingError` naming it.

Reference: https://filesystem-spec.readthedocs.io/ (``fsspec.open``, random-access files).
"""

from __future__ import annotations

import hashlib
import os
from typing import IO, Any

from pipeline._io import sha256_file
from pipeline.errors import RecordingError

__all__ = ["is_url", "name", "open_binary", "size", "sha256"]


def is_url(path: str | os.PathLike[str]) -> bool:
    """True for ``scheme://...`` (read through fsspec), False for a plain path."""
    return "://" in str(path)


def name(path: str | os.PathLike[str]) -> str:
    """The file's name without its folder, for plain paths and URLs alike."""
    return str(path).rstrip("/").rsplit("/", 1)[-1]


def _fsspec() -> Any:
    try:
        import fsspec
    except ImportError as e:
        raise RecordingError(
            f"reading a recording by URL needs fsspec ({e}); install it with "
            "`pip install 'softik[cluster]'`, or pass a plain path"
        ) from e
    return fsspec


def _missing(path: str | os.PathLike[str]) -> RecordingError:
    return RecordingError(
        f"recording {str(path)!r} not found; record one with `softik record --out {path}`"
    )


def _unreadable(path: str | os.PathLike[str], e: Exception) -> RecordingError:
    return RecordingError(f"cannot read recording {str(path)!r}: {type(e).__name__}: {e}")


def open_binary(path: str | os.PathLike[str]) -> IO[bytes]:
    """Open the recording for random-access binary reading (the caller closes it).

    Raises:
        RecordingError: It does not exist, cannot be read, or its URL scheme is not available.
    """
    try:
        if not is_url(path):
            if not os.path.isfile(path):
                raise _missing(path)
            return open(path, "rb")  # noqa: SIM115  (returned to the caller)
        return _fsspec().open(str(path), "rb").open()
    except FileNotFoundError as e:
        raise _missing(path) from e
    except (OSError, ValueError, ImportError) as e:  # permissions, bad URL, missing s3fs, ...
        raise _unreadable(path, e) from e


def size(path: str | os.PathLike[str]) -> int:
    """The recording's size [bytes].

    Raises:
        RecordingError: It does not exist or cannot be read.
    """
    with open_binary(path) as fh:
        return fh.seek(0, os.SEEK_END)


def sha256(path: str | os.PathLike[str], chunk: int = 1 << 20) -> str:
    """Hex sha256 of the recording's bytes, read in chunks (bounded memory).

    Raises:
        RecordingError: It does not exist or cannot be read.
    """
    if not is_url(path):
        try:
            return sha256_file(path, chunk)
        except FileNotFoundError as e:
            raise _missing(path) from e
        except OSError as e:
            raise _unreadable(path, e) from e
    h = hashlib.sha256()
    with open_binary(path) as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()
