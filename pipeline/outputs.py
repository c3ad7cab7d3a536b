"""The one guarded writer every stage writes its outputs with.

A stage claims its output before it looks at it (:func:`claim` for one file, :func:`write_set`
for a set of files). A claim

- refuses a file the stage does not own. The owner is read from the file's own provenance:
  the MCAP metadata of a recording, the Parquet metadata of a shape table, the manifest of an
  ``.npz``, the ``schema`` of a JSON document; files that carry none (CSV, PNG, Markdown) are
  owned by the writer whose output-set manifest (``.softik-WRITER.json`` in their folder) lists
  them. An empty file, or a damaged file of the stage's own format, is replaced;
- locks the output (``flock`` on ``.NAME.lock`` beside it), so a second writer is refused in one
  line naming the first; the lock dies with its holder, so a kill never leaves it held;
- removes the temporaries a killed run left beside the output (``.NAME.XXXXXXXX.tmp`` from
  :func:`pipeline._io.atomic_path`), which nothing else can be writing while the lock is held;
- turns an I/O error (a full disk, a read-only folder, a folder in the way) into one
  :class:`~pipeline.errors.OutputError` line saying what was kept and what to do.

Files are written atomically by :mod:`pipeline._io`; a set is written as a set: every member
is staged, the manifest is marked pending, the members are renamed into place and the manifest
is completed last, so a set is up to date (:func:`set_is_current`) only when the manifest is
complete, records the same provenance and every member still has its recorded sha256.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import re
import time
import zipfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from pipeline._io import atomic_write_text, canonical_json, sha256_bytes, sha256_file
from pipeline.errors import OutputError

__all__ = [
    "DAMAGED",
    "FOREIGN",
    "WRITERS",
    "claim",
    "os_error_line",
    "owner_of",
    "set_is_current",
    "set_manifest_path",
    "write_set",
]

WRITERS = ("record", "extract", "import-csv", "fit", "export", "validate", "evaluate", "gap")
"""The stages that write pipeline outputs."""

FOREIGN = "foreign"
"""Owner of a readable file that carries no softik provenance (not ours to replace)."""

DAMAGED = "damaged"
"""Owner of a file whose provenance cannot be read (truncated or corrupted)."""

_MAGIC = ((b"PAR1", "parquet"), (b"PK\x03\x04", "npz"))  # MCAP's: pipeline.recording.layout
_SUFFIX_FORMAT = {".mcap": "mcap", ".parquet": "parquet", ".npz": "npz", ".json": "json"}
_JSON_SCHEMAS = {
    "softik.selected": "validate",
    "softik.closed_loop": "evaluate",
    "softik.reality_gap": "gap",
}
_SET_SCHEMA = "softik.outputs"


def _format_of_bytes(head: bytes) -> str:
    from pipeline.recording.layout import MAGIC

    if head.startswith(MAGIC):
        return "mcap"
    for magic, fmt in _MAGIC:
        if head.startswith(magic):
            return fmt
    return "json" if head.lstrip()[:1] == b"{" else "other"


def _format(path: Path) -> str:
    with open(path, "rb") as fh:
        return _format_of_bytes(fh.read(16))


def _expected_format(dest: Path) -> str:
    return _SUFFIX_FORMAT.get(dest.suffix, "other")


def set_manifest_path(home: Path, writer: str) -> Path:
    """The manifest of ``writer``'s output set in the folder ``home``."""
    return Path(home) / f".softik-{writer}.json"


def _read_set_manifest(path: Path) -> dict[str, Any] | None:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    ok = isinstance(doc, dict) and doc.get("schema") == _SET_SCHEMA
    return doc if ok and isinstance(doc.get("files"), dict) else None


def _listed_owner(path: Path) -> str:
    """The writer whose set manifest in ``path``'s folder lists it, else FOREIGN."""
    for manifest in sorted(path.parent.glob(".softik-*.json")):
        doc = _read_set_manifest(manifest)
        if doc is None:
            continue
        home = manifest.parent
        for rel in doc["files"]:
            if (home / rel).resolve() == path.resolve():
                return str(doc.get("writer"))
    return FOREIGN


def _table_owner(path: Path) -> str:
    from pipeline.errors import TableError
    from pipeline.table import read_metadata

    try:
        meta = read_metadata(path)
    except TableError as e:
        return FOREIGN if "no softik metadata" in str(e) else DAMAGED
    writer = meta.get("writer")
    if writer in WRITERS:
        return str(writer)
    return "import-csv" if "alpha" in (meta.get("source") or {}) else "extract"


def _npz_owner(path: Path) -> str:
    from pipeline.runtime._npz import MANIFEST_MEMBER
    from pipeline.runtime.bundle import BUNDLE_SCHEMA
    from pipeline.runtime.model import MODEL_SCHEMA

    try:
        with zipfile.ZipFile(path) as zf:
            manifest = json.loads(zf.read(MANIFEST_MEMBER).decode("utf-8"))
    except KeyError:
        return FOREIGN  # a zip or .npz without a softik manifest
    except Exception:  # noqa: BLE001 - any failure to read a damaged zip means damaged
        return DAMAGED
    schema = manifest.get("schema") if isinstance(manifest, dict) else None
    return {MODEL_SCHEMA: "fit", BUNDLE_SCHEMA: "export"}.get(schema, FOREIGN)


def _recording_owner(path: Path) -> str:
    from pipeline.errors import RecordingError
    from pipeline.recording.metadata import read_metadata

    try:
        read_metadata(path)
    except RecordingError:
        return DAMAGED  # unfinished, damaged or not softik's: never replaced by another stage
    return "record"


def _json_owner(path: Path) -> str:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError):
        return DAMAGED
    schema = doc.get("schema") if isinstance(doc, dict) else None
    if schema == _SET_SCHEMA:
        return str(doc.get("writer"))
    if isinstance(schema, str) and schema in _JSON_SCHEMAS:
        return _JSON_SCHEMAS[schema]
    return _listed_owner(path)


def owner_of(path: str | os.PathLike[str]) -> str:
    """Which stage wrote the file at ``path``, read from its own provenance.

    Returns:
        A name from :data:`WRITERS`, :data:`FOREIGN` (readable, not written by softik) or
        :data:`DAMAGED` (its provenance cannot be read).
    """
    path = Path(path)
    fmt = _format(path)
    if fmt == "mcap":
        return _recording_owner(path)
    if fmt == "parquet":
        return _table_owner(path)
    if fmt == "npz":
        return _npz_owner(path)
    if fmt == "json":
        return _json_owner(path)
    return _listed_owner(path)


def _refusal(dest: Path, writer: str) -> str | None:
    """Why ``writer`` may not replace ``dest``, or None when it may."""
    if dest.is_dir():
        return (
            f"{dest} is a folder; --out must name a file, "
            f"like {dest / ('NAME' + (dest.suffix or '.out'))}"
        )
    if not dest.exists() or dest.stat().st_size == 0:
        return None
    owner = owner_of(dest)
    if owner == writer:
        return None
    if owner == DAMAGED and _format(dest) == _expected_format(dest) != "mcap":
        return None  # a damaged file of our own format holds nothing anyone can read
    if owner == DAMAGED and writer == "record":
        return None  # record decides itself (resume, or --force) what to do with its file
    what = {
        FOREIGN: "a file softik did not write",
        DAMAGED: f"a damaged or unfinished {_format(dest).upper()} file",
        "record": "a raw recording",
    }.get(owner, f"the output of softik {owner}")
    return (
        f"{dest} is {what}; softik {writer} does not replace it: "
        "choose another --out, or move the file away yourself"
    )


def _kept(dest: Path, existed: bool) -> str:
    return f"{dest} was kept as it was" if existed else f"nothing was written to {dest}"


def os_error_line(dest: Path, e: OSError, existed: bool, needs: str = "") -> str:
    """One line for an I/O error while writing ``dest``: what happened, kept, what to do."""
    where = f" ({e.filename})" if e.filename and str(e.filename) != str(dest) else ""
    kept = _kept(dest, existed)
    if e.errno in (errno.ENOSPC, errno.EDQUOT):
        need = f" ({needs})" if needs else ""
        return f"the disk is full while writing {dest}{where}; {kept}; free some space{need} and run again"
    if e.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return (
            f"cannot write {dest}{where}: {e.strerror}; {kept}; "
            f"make {dest.parent} writable or choose another --out"
        )
    if e.errno in (errno.EISDIR, errno.ENOTDIR):
        return (
            f"cannot write {dest}{where}: {e.strerror}; {kept}; --out must name a file in a folder"
        )
    return f"cannot write {dest}{where}: {e.strerror or e}; {kept}; fix the cause and run again"


_TEMP = r"\.{name}\.[a-z0-9_]{{8}}\.tmp"


def _remove_own_temporaries(dest: Path) -> None:
    """Delete the ``.NAME.XXXXXXXX.tmp`` files a killed writer of ``dest`` left behind."""
    pattern = re.compile(_TEMP.format(name=re.escape(dest.name)))
    with contextlib.suppress(OSError):
        for tmp in dest.parent.iterdir():
            if pattern.fullmatch(tmp.name):
                with contextlib.suppress(OSError):
                    tmp.unlink()


class _Lock:
    """An exclusive ``flock`` on ``.NAME.lock`` beside ``dest``, naming its holder inside."""

    def __init__(self, dest: Path, writer: str) -> None:
        self.path = dest.with_name(f".{dest.name}.lock")
        self.dest, self.writer = dest, writer
        self.fd: int | None = None

    def acquire(self) -> None:
        while True:
            fd = os.open(self.path, os.O_CREAT | os.O_RDWR, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 512, 0).decode("utf-8", "replace").strip() or "another run"
                os.close(fd)
                raise OutputError(
                    f"{self.dest} is being written by {holder}; wait for it to finish, or stop it"
                ) from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:  # not a lock file its last holder unlinked while we opened it
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        since = time.strftime("%H:%M:%S")
        os.pwrite(fd, f"softik {self.writer} (pid {os.getpid()}, since {since})".encode(), 0)
        self.fd = fd

    def release(self) -> None:
        if self.fd is not None:
            with contextlib.suppress(OSError):
                self.path.unlink()
            os.close(self.fd)
            self.fd = None


@contextlib.contextmanager
def _guarded(dests: Sequence[Path], writer: str, needs: str = "") -> Iterator[None]:
    """Check, lock and clean every destination; map I/O errors to one line."""
    existed = {d: d.is_file() for d in dests}
    locks: list[_Lock] = []
    try:
        for dest in sorted(set(dests)):
            reason = _refusal(dest, writer)
            if reason:
                raise OutputError(reason)
            dest.parent.mkdir(parents=True, exist_ok=True)
            lock = _Lock(dest, writer)
            lock.acquire()
            locks.append(lock)
            reason = _refusal(dest, writer)  # another writer may have finished meanwhile
            if reason:
                raise OutputError(reason)
            _remove_own_temporaries(dest)
        yield
    except OSError as e:
        dest = next((d for d in dests if e.filename and str(d) in str(e.filename)), dests[0])
        raise OutputError(os_error_line(dest, e, existed.get(dest, False), needs)) from e
    finally:
        for lock in reversed(locks):
            lock.release()


@contextlib.contextmanager
def claim(dest: str | os.PathLike[str], writer: str, *, needs: str = "") -> Iterator[Path]:
    """Hold ``dest`` for ``writer`` while the body checks it and writes it atomically.

    Args:
        dest: The output file.
        writer: The stage, one of :data:`WRITERS`.
        needs: What the write needs, said when the disk is full (e.g. "about 2x the
            recording's size").

    Raises:
        OutputError: ``dest`` belongs to someone else or is a folder, another run holds it,
            or an I/O error stopped the write (``dest`` is then unchanged).
    """
    dest = Path(dest)
    with _guarded([dest], writer, needs):
        yield dest


def _set_doc(
    writer: str, home: Path, hashes: Mapping[Path, str], provenance: Any, pending: bool
) -> str:
    files = {os.path.relpath(p, home): h for p, h in hashes.items()}
    doc = {
        "schema": _SET_SCHEMA,
        "writer": writer,
        "pending": pending,
        "provenance": provenance,
        "files": files,
    }
    return canonical_json(doc) + "\n"


def set_is_current(
    writer: str, home: str | os.PathLike[str], paths: Sequence[Path], provenance: Any
) -> bool:
    """True when ``writer``'s set in ``home`` is complete, of ``provenance``, and untouched."""
    home = Path(home)
    doc = _read_set_manifest(set_manifest_path(home, writer))
    if doc is None or doc.get("pending") or doc.get("writer") != writer:
        return False
    if doc.get("provenance") != json.loads(canonical_json(provenance)):
        return False
    wanted = {os.path.relpath(p, home) for p in paths}
    if set(doc["files"]) != wanted:
        return False
    try:
        return all(sha256_file(home / rel) == h for rel, h in doc["files"].items())
    except OSError:
        return False


def write_set(
    writer: str,
    home: str | os.PathLike[str],
    files: Mapping[Path, bytes],
    provenance: Any,
) -> None:
    """Write ``files`` (path to bytes) as one set owned by ``writer``, recorded in ``home``.

    Every member is staged beside its destination first; the manifest
    (:func:`set_manifest_path`) is then written as pending, the members are renamed into place,
    and the manifest is completed. A kill at any moment leaves either the old set, or a set
    whose manifest is pending or whose hashes differ: never one that looks up to date.

    Raises:
        OutputError: A member belongs to someone else, another run holds it, or an I/O error
            stopped the write.
    """
    import tempfile

    home = Path(home)
    manifest = set_manifest_path(home, writer)
    dests = [Path(p) for p in files]
    with _guarded([*dests, manifest], writer):
        staged: dict[Path, Path] = {}
        try:
            for dest, data in files.items():
                dest = Path(dest)
                fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
                staged[dest] = Path(tmp)
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data)
                    fh.flush()
                    os.fsync(fh.fileno())
                os.chmod(tmp, 0o644)
            hashes = {d: sha256_bytes(bytes(files[d])) for d in staged}
            atomic_write_text(manifest, _set_doc(writer, home, hashes, provenance, True))
            for dest, tmp in staged.items():
                os.replace(tmp, dest)
            atomic_write_text(manifest, _set_doc(writer, home, hashes, provenance, False))
        finally:
            for tmp in staged.values():
                with contextlib.suppress(FileNotFoundError):
                    tmp.unlink()
