"""Where a command's outputs may go, and writing them all or nothing: the one guard of every writer.

Every ``tyre-wave`` command that writes (``validate``, ``estimate``,
``make-example-bag``, ``replay --record-out``, ``force-psd --out``,
``figures``, ``campaign``, ``fit --out``) calls :func:`check_outputs` with its
inputs before any work starts, ``--overwrite`` or not: an output that is, lies
inside, or (when it replaces a whole folder) contains an input is refused in
one line naming both, and nothing is written or deleted.  Symbolic links are
resolved, so a link to a recording is the recording.

:class:`Staging` is the hidden folder in the output folder that everything is
written into first and renamed into place from together, so that a failed
write (a full disk, a file-size limit, an I/O error, a read-only file system)
or SIGTERM leaves the outputs complete or absent; :func:`write_failed` turns
such a failure into the one line every writer prints.

Standard library only.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import sqlite3
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

from .errors import TyreWaveError, short_reason

__all__ = ['WRITE_ERRORS', 'OutputError', 'OutputWriteError', 'Staging', 'check_outputs', 'write_failed',
           'write_staged']

#: What a failed write raises: the OS (ENOSPC, EFBIG, EIO, EROFS, EACCES ...) and sqlite3 (a bag's storage).
WRITE_ERRORS: tuple[type[BaseException], ...] = (OSError, sqlite3.Error)


class OutputError(TyreWaveError):
    """An output that would be, contain or lie inside an input (one line naming both).

    Not a ``ValueError``: neither path is a bad value by itself, and the
    commands' ``except ValueError`` clauses speak of the model's answers.
    """


class OutputWriteError(TyreWaveError):
    """Writing the outputs failed (full disk, file too large, I/O error, read-only); nothing was changed."""


def _resolved(path: str | os.PathLike[str]) -> Path:
    return Path(os.path.realpath(os.fspath(path)))


def _within(inner: Path, outer: Path) -> bool:
    """Whether ``inner`` is ``outer`` or lies inside it (both resolved)."""
    return inner == outer or outer in inner.parents


def check_outputs(out: str | os.PathLike[str], inputs: Iterable[tuple[str, str | os.PathLike[str] | None]], *,
                  option: str = '--out', names: Sequence[str] | None = None) -> None:
    """Refuse an output that would write into, replace or delete an input.

    Parameters
    ----------
    out:
        The output as given on the command line.
    inputs:
        ``(what, path)`` of every input, ``what`` as the message names it
        ("the input bag", "--config"); ``None`` paths are skipped.
    option:
        The option that named ``out``, for the message.
    names:
        ``None``: ``out`` is one file or bag, created or replaced as a whole;
        it must not be, contain or lie inside an input.  A sequence: ``out``
        is a folder written into (created if needed) and these are the names
        of what is created or replaced in it; the folder must not be or lie
        inside an input, and each ``out/name`` must not be, contain or lie
        inside one.

    Raises
    ------
    OutputError
        One line naming the output, the input and how they overlap.
    """
    target = _resolved(out)
    for what, given in inputs:
        if given is None:
            continue
        source = _resolved(given)
        label = f'{what} {given}'
        if target == source:
            raise OutputError(f'{option} {out} is {label}; choose an output outside it (--overwrite does not '
                              'change this: the input would be destroyed)')
        if _within(target, source):
            raise OutputError(f'{option} {out} lies inside {label}; choose an output outside it (--overwrite does '
                              'not change this)')
        if names is None:
            if _within(source, target):
                raise OutputError(f'{option} {out} contains {label}; writing it would delete the input; choose '
                                  'another output')
            continue
        for name in names:
            child = _resolved(target / name)
            if _within(child, source) or _within(source, child):
                how = 'is' if child == source else ('contains' if _within(source, child) else 'lies inside')
                raise OutputError(f'{option} {out}: the output {Path(out) / name} {how} {label}; choose another '
                                  f'{option} (--overwrite would destroy the input)')


def write_failed(exc: BaseException, where: str | os.PathLike[str], what: str = 'the results') -> OutputWriteError:
    """Return the one-line error of a failed write of ``what`` into ``where`` (raise it ``from None``)."""
    reason = getattr(exc, 'strerror', None) or short_reason(exc, 200)
    return OutputWriteError(f'cannot write {what} into {where} ({reason}); nothing was changed there')


class Staging:
    """A hidden folder in ``out_dir`` that outputs are written into, then renamed into place together.

    The name is chosen before the folder is made, so that an exception at any
    point (SIGTERM is one in the CLI) leaves :meth:`cleanup` knowing what to
    delete; folders created for ``out_dir`` are removed again unless the run
    committed.  Renames need no space: a full disk fails before the commit,
    never inside it.
    """

    def __init__(self, out_dir: str | os.PathLike[str], prefix: str = 'partial') -> None:
        self.out_dir = Path(out_dir)
        self.created: list[Path] = []
        self.path = self.out_dir / f'.{prefix}.partial-{secrets.token_hex(6)}'
        self.made = False

    def create(self) -> Path:
        """Create ``out_dir`` (and missing parents) and the hidden folder; return the hidden folder."""
        p = self.out_dir
        missing = []
        while not p.exists() and p.parent != p:
            missing.append(p)
            p = p.parent
        for folder in reversed(missing):
            self.created.insert(0, folder)
            folder.mkdir(exist_ok=True)
        self.made = True
        self.path.mkdir()
        return self.path

    def commit(self, names: Iterable[str], stale: Iterable[str] = ()) -> None:
        """Move ``names`` (files or folders) from the hidden folder into ``out_dir``; delete ``stale`` outputs there.

        An existing folder or symbolic link of the same name is moved into the
        hidden folder first (deleted with it by :meth:`cleanup`, a link's
        target untouched); a file is replaced.
        ``stale`` are outputs of an earlier run that this run no longer makes.
        """
        names = list(names)
        for i, name in enumerate(names):
            target = self.out_dir / name
            if target.is_symlink() or target.is_dir():
                target.rename(self.path / f'.old-{i}')
            os.replace(self.path / name, target)
        for name in stale:
            if name not in names:
                with contextlib.suppress(FileNotFoundError):
                    (self.out_dir / name).unlink()
        self.created = []

    def cleanup(self) -> None:
        """Delete the hidden folder, and the folders created for ``out_dir`` if the run did not commit."""
        if self.made:
            shutil.rmtree(self.path, ignore_errors=True)
        for p in self.created:
            with contextlib.suppress(OSError):
                p.rmdir()


def write_staged(out_dir: str | os.PathLike[str], prefix: str, names: Sequence[str],
                 write: Callable[[Path], None]) -> list[Path]:
    """Write ``names`` into ``out_dir`` all together or not at all; return their paths there.

    ``write(folder)`` writes them into a :class:`Staging` folder, which is then committed. A failed
    write (:data:`WRITE_ERRORS`) is one :class:`OutputWriteError` naming ``out_dir``; any other
    exception (SIGTERM is one in the CLI) passes through. Either way ``out_dir`` is left as it was.
    """
    staging = Staging(out_dir, prefix)
    try:
        staging.create()
        write(staging.path)
        staging.commit(names)
    except WRITE_ERRORS as exc:
        raise write_failed(exc, out_dir) from None
    finally:
        staging.cleanup()
    return [Path(out_dir) / name for name in names]
