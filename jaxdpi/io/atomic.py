"""Atomic writes (HDF5, text, any file by name): write a temporary file, then ``os.replace``.

An interrupted write (Ctrl-C, a full disk, a crash) leaves either the old file or the
new one, never a half-written file. Used by every results file that is appended to as
a run goes (:mod:`jaxdpi.io.hdf5_results`, :mod:`jaxdpi.io.sweep_results`), by the
JSON summaries and XDMF sidecars (:func:`atomic_write_text`) and by figures and
``.npz`` files (:func:`atomic_write_file`).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import h5py


def atomic_write_file(path, write) -> None:
    """Have ``write(tmp_path)`` write the file, then move it over ``path`` atomically (0644).

    The one implementation behind every writer here. For writers that want a file name
    rather than a stream (``fig.savefig``, ``np.savez``): the temporary name sits next to
    ``path`` and ends in the same suffix, so writers that choose a format by the suffix
    (or append one) see the real one. On any failure (Ctrl-C included) the temporary
    file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}"
    )
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; results are for sharing
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def atomic_h5(path, write, copy: bool = True) -> None:
    """Apply ``write(h5py.File)`` to ``path`` atomically.

    Args:
        path: the HDF5 file. write: callable taking the open file.
        copy: start from a copy of the existing file (append); False starts empty.
    """
    path = Path(path)

    def write_h5(tmp):
        mode = "w"
        if copy and path.exists():
            shutil.copyfile(path, tmp)
            mode = "a"
        with h5py.File(tmp, mode) as f:
            write(f)

    atomic_write_file(path, write_h5)


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (temporary file, then ``os.replace``; 0644)."""
    atomic_write_file(path, lambda tmp: Path(tmp).write_text(text))


def refuse_other_run(path, schema: str, config_hash: str, what: str = "configuration") -> bool:
    """Check an existing results file before a run appends to it.

    Returns False if ``path`` does not exist, True if it holds ``schema`` results of the
    same configuration (``config_hash`` attribute); raises ValueError naming the file
    otherwise (another schema, or results of another ``what``)."""
    path = Path(path)
    if not path.exists():
        return False
    with h5py.File(path, "r") as f:
        if f.attrs.get("schema") != schema:
            raise ValueError(f"{path} is not a {schema} file")
        if f.attrs.get("config_hash") != config_hash:
            raise ValueError(
                f"{path} holds results of a different {what}; "
                "choose another output folder (or delete the file) to start afresh"
            )
    return True
