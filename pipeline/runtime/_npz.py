"""Deterministic, pickle-free ``.npz`` files with an embedded JSON manifest.

``numpy.savez`` stamps every member with the current time, so two saves of the same arrays
differ. This writer uses a fixed timestamp, a sorted member order and ``np.lib.format`` with
``allow_pickle=False``, so the same arrays and manifest always give the same bytes. The
manifest is stored as the member ``__manifest__.json`` and records the sha256 of every array's
``.npy`` bytes; :func:`read_npz` checks them all.

numpy and the standard library only: the runtime loads bundles with this module.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import struct
import zipfile
import zlib
from collections.abc import Mapping
from typing import Any

import numpy as np

from pipeline._io import atomic_path, canonical_json
from pipeline.errors import BundleError

__all__ = ["write_npz", "read_npz", "MANIFEST_MEMBER"]

MANIFEST_MEMBER = "__manifest__.json"
# What zipfile raises on a damaged archive besides BadZipFile: a flipped flag bit says
# "encrypted" (RuntimeError) or names an unknown compression (NotImplementedError), a flipped
# data bit breaks the deflate stream (zlib.error), a flipped size or offset runs off the end.
_DAMAGE = (
    zipfile.BadZipFile,
    zlib.error,
    RuntimeError,
    NotImplementedError,
    OSError,
    EOFError,
    ValueError,
    OverflowError,
    struct.error,
    KeyError,
    UnicodeDecodeError,
)
_EPOCH = (1980, 1, 1, 0, 0, 0)


def _npy_bytes(arr: np.ndarray) -> bytes:
    if arr.dtype.hasobject:
        raise BundleError(
            f"array of dtype {arr.dtype} cannot be stored without pickle; use a numeric dtype"
        )
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.ascontiguousarray(arr), allow_pickle=False)
    return buf.getvalue()


def write_npz(
    path: str | os.PathLike[str], arrays: Mapping[str, np.ndarray], manifest: Mapping[str, Any]
) -> None:
    """Write ``arrays`` and ``manifest`` to ``path`` atomically and deterministically.

    Args:
        path: Destination ``.npz`` file.
        arrays: Name to array; names must not contain '/' or start with '__'.
        manifest: JSON-serialisable metadata. Its key ``arrays`` is filled in here with the
            sha256, dtype and shape of every array.
    """
    members: dict[str, bytes] = {}
    checksums: dict[str, dict[str, Any]] = {}
    for name in sorted(arrays):
        if "/" in name or name.startswith("__"):
            raise BundleError(f"array name {name!r} is not allowed; use plain identifiers")
        arr = np.asarray(arrays[name])
        data = _npy_bytes(arr)
        members[f"{name}.npy"] = data
        checksums[name] = {
            "sha256": hashlib.sha256(data).hexdigest(),
            "dtype": arr.dtype.str,
            "shape": list(arr.shape),
        }
    full = dict(manifest)
    full["arrays"] = checksums
    members[MANIFEST_MEMBER] = canonical_json(full).encode("utf-8")
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=6) as zf:
            for name in sorted(members):
                info = zipfile.ZipInfo(name, date_time=_EPOCH)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                zf.writestr(info, members[name])


def read_npz(
    path: str | os.PathLike[str], *, read_only: bool = True
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read an ``.npz`` written by :func:`write_npz`, checking every checksum.

    Returns:
        The arrays (read-only unless ``read_only`` is False) and the manifest.

    Raises:
        BundleError: The file is missing, truncated, not a zip, lacks a manifest, holds an
            array that needs pickle, or an array's bytes do not match the manifest.
    """
    try:
        zf = zipfile.ZipFile(path, "r")
    except FileNotFoundError as e:
        raise BundleError(f"{path}: no such file; run the stage that writes it first") from e
    except IsADirectoryError as e:
        raise BundleError(f"{path} is a folder; name an .npz file") from e
    except _DAMAGE as e:
        raise BundleError(
            f"{path}: not a valid .npz (truncated or corrupted zip: {e}); re-create it"
        ) from e
    with zf:
        names = set(zf.namelist())
        if MANIFEST_MEMBER not in names:
            raise BundleError(
                f"{path}: no {MANIFEST_MEMBER}; this is not a softik file, re-create it with softik"
            )
        try:
            manifest = json.loads(zf.read(MANIFEST_MEMBER).decode("utf-8"))
        except _DAMAGE as e:
            raise BundleError(f"{path}: unreadable manifest ({e}); re-create the file") from e
        listed = manifest.get("arrays") if isinstance(manifest, dict) else None
        if not isinstance(listed, dict):
            raise BundleError(f"{path}: manifest lists no arrays; re-create the file")
        extra = sorted(n for n in names - {MANIFEST_MEMBER} if n[:-4] not in listed)
        if extra:
            raise BundleError(
                f"{path}: members {extra} are not in the manifest; the file was tampered with"
            )
        arrays: dict[str, np.ndarray] = {}
        for name, meta in listed.items():
            member = f"{name}.npy"
            if not isinstance(meta, dict):
                raise BundleError(
                    f"{path}: manifest entry of {name!r} is malformed; re-create the file"
                )
            if member not in names:
                raise BundleError(
                    f"{path}: array {name!r} listed in the manifest is missing; re-create the file"
                )
            try:
                data = zf.read(member)
            except _DAMAGE as e:
                raise BundleError(
                    f"{path}: array {name!r} is unreadable ({e}); re-create the file"
                ) from e
            if hashlib.sha256(data).hexdigest() != meta.get("sha256"):
                raise BundleError(
                    f"{path}: checksum mismatch for array {name!r}; the file was modified or corrupted"
                )
            try:
                arr = np.lib.format.read_array(io.BytesIO(data), allow_pickle=False)
            except ValueError as e:
                raise BundleError(
                    f"{path}: array {name!r} needs pickle to load, which softik refuses"
                ) from e
            if read_only:
                arr.setflags(write=False)
            arrays[name] = arr
    return arrays, manifest
