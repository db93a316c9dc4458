"""Write files atomically: a reader never sees a half-written file, a failure leaves none behind."""

from __future__ import annotations

import io
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike, write: Callable[[IO], None], *, text: bool = False) -> Path:
    """Call ``write(fh)`` on a temporary file next to ``path``, then rename it to ``path``.

    ``fh`` is a binary file object, or a text one (UTF-8, ``newline=""``) when ``text`` is true.
    Binary content is built in memory first and written in one go: a writer such as a zip
    archive (``.npz``) that fails half-way on a full disk would otherwise leave a broken object
    behind, complaining when it is collected. Parent directories are created. A failure of the
    system is an ``OSError`` naming ``path``. Returns ``path`` as a :class:`~pathlib.Path`.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        if text:
            with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
                write(fh)
        else:
            buffer = io.BytesIO()
            write(buffer)
            with os.fdopen(fd, "wb") as fh:
                fh.write(buffer.getbuffer())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not exc.filename and exc.errno:
            raise OSError(exc.errno, exc.strerror, str(path)) from exc
        raise
    return path
