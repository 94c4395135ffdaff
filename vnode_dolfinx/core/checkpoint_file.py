"""The checkpoint file: a versioned NumPy ``.npz`` archive, written atomically.

Pure file handling (NumPy, the standard library), no MPI: the scene side (what goes
in, collective gathers, restoring) is :mod:`vnode_dolfinx.dynamics.checkpoint`, the
format is described in docs/reliability.md.

A file is an uncompressed zip archive with one ``.npy`` member per array (each with
the zip CRC-32 of its bytes) and a member ``meta``: UTF-8 JSON with the format name
(:data:`FORMAT`), its version (:data:`VERSION`), a SHA-256 of every array and what the
writer adds (the scene's description, step, time, rank count).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np

__all__ = [
    "FORMAT",
    "VERSION",
    "CheckpointError",
    "array_digest",
    "read_checkpoint_file",
    "save_arrays",
    "write_checkpoint_file",
]

#: Name of the file format, stored in every checkpoint.
FORMAT = "vnode-dolfinx-checkpoint"
#: Version of the format this module writes and reads.
VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be written, read or restored; the message says why
    (truncated, corrupted, other version, other mesh, other scene)."""


# ---------------------------------------------------------------------- the file
def array_digest(name: str, a: np.ndarray) -> str:
    """SHA-256 (hex) of an array with its name, dtype and shape."""
    h = hashlib.sha256()
    h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
    h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def save_arrays(f, arrays: dict[str, np.ndarray]) -> None:
    """Write ``arrays`` to the open binary file ``f`` as an ``.npz`` archive."""
    np.savez(f, **arrays)


def write_checkpoint_file(path, arrays: dict[str, np.ndarray], meta: dict) -> None:
    """Write one checkpoint file atomically (not collective; rank 0 of a scene does it).

    ``arrays`` and the JSON-able ``meta`` (a SHA-256 of every array is added) go to a
    temporary name in the same directory, which is flushed, synced and renamed over
    ``path``; on any failure the temporary file is removed and ``path`` is untouched.

    Raises:
        OSError: when the file cannot be written.
    """
    path = Path(path)
    meta = dict(meta)
    meta["sha256"] = {k: array_digest(k, v) for k, v in arrays.items()}
    out = dict(arrays)
    out["meta"] = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            save_arrays(f, out)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    try:  # make the rename itself durable
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:  # pragma: no cover - directories that cannot be synced
        pass


def read_checkpoint_file(path) -> tuple[dict, dict[str, np.ndarray]]:
    """Read and verify one checkpoint file (not collective).

    Returns:
        ``(meta, arrays)``: the JSON header and the arrays by name.

    Raises:
        CheckpointError: for a missing, truncated or corrupted file (zip CRC-32 of
            every member, SHA-256 of every array), another format or another version.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path}: no such file")
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, EOFError) as e:
        raise CheckpointError(
            f"checkpoint {path} is truncated or incomplete (its zip directory cannot be "
            f"read: {e}); was the write interrupted?"
        ) from e
    arrays = {}
    with zf:
        names = zf.namelist()
        if "meta.npy" not in names:
            raise CheckpointError(f"checkpoint {path}: not a {FORMAT} file (no meta member)")
        for name in names:
            try:
                raw = zf.read(name)  # checks the member's CRC-32
                a = np.load(io.BytesIO(raw), allow_pickle=False)
            except (zipfile.BadZipFile, ValueError, OSError, EOFError) as e:
                raise CheckpointError(
                    f"checkpoint {path} is corrupted: member {name} fails its checksum or "
                    f"cannot be read ({e})"
                ) from e
            arrays[name[:-4] if name.endswith(".npy") else name] = a
    try:
        meta = json.loads(arrays.pop("meta").tobytes().decode())
    except (ValueError, UnicodeDecodeError) as e:
        raise CheckpointError(f"checkpoint {path} is corrupted: unreadable meta ({e})") from e
    if meta.get("format") != FORMAT:
        raise CheckpointError(
            f"checkpoint {path}: format {meta.get('format')!r}, expected {FORMAT!r}"
        )
    if meta.get("version") != VERSION:
        raise CheckpointError(
            f"checkpoint {path} has format version {meta.get('version')!r}; this "
            f"vnode_dolfinx reads version {VERSION} only"
        )
    sums = meta.get("sha256", {})
    if set(sums) != set(arrays):
        raise CheckpointError(f"checkpoint {path} is corrupted: the list of arrays differs")
    for k, a in arrays.items():
        if array_digest(k, a) != sums[k]:
            raise CheckpointError(f"checkpoint {path} is corrupted: SHA-256 of {k} differs")
    return meta, arrays
