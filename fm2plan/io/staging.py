"""Atomic outputs: a file written to a temporary file in the target's folder, then renamed into
place (:func:`atomic_path`); a set of files rendered into a staging folder, then moved into the
output folder together (:func:`staged_folder` and :func:`commit`, the one commit ``run`` makes
of a team's folder and of a several-team run's top level); the commits of a several-team run are
one :func:`transaction` (all its folders, or none of them).

An error while writing leaves neither a half-written output nor a stray temporary file, and an
existing output is never replaced unless ``overwrite=True`` (the CLI's ``--overwrite``). The CLI
should call :func:`check_writable` on every planned output *before* any planning work starts, so a
long run never fails at the very end because ``mission.png`` already exists. An OS error while
writing (a full disk) becomes one :class:`OutputError` line (:func:`writing`); a Ctrl-C during a
commit waits until its last file is in place.

This module imports the standard library only.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from fm2plan.errors import OutputError

__all__ = [
    "atomic_path",
    "check_writable",
    "commit",
    "new_folders",
    "remove",
    "remove_folders",
    "staged_folder",
    "transaction",
    "Undo",
    "write_bytes",
    "write_error",
    "write_text",
    "writing",
]


def _exists_error(path: Path) -> OutputError:
    return OutputError(f"output file {path.name} exists; use --overwrite to replace it", str(path))


def _file_mode() -> int:
    """``0o666`` minus the process umask: the mode a plain ``open(path, "w")`` would give."""
    old = os.umask(0)
    os.umask(old)
    return 0o666 & ~old


def write_error(e: OSError, target: str | os.PathLike) -> OutputError:
    """The one line of an OS error while writing ``target`` (a folder or file):
    ``no space left on device writing <target> (<file>; nothing written)``."""
    reason = (e.strerror or str(e) or type(e).__name__).strip().splitlines()[0]
    reason = reason[:1].lower() + reason[1:]
    name = Path(e.filename).name if isinstance(e.filename, (str, os.PathLike)) and e.filename else None
    if name and name.startswith(".fm2plan-"):
        name = None  # the staging folder: not the user's
    if name and name.startswith(".") and name.endswith(".tmp"):
        name = name[1:].rsplit(".", 2)[0]  # an atomic write's temporary file: the target's name
    return OutputError(
        f"{reason} writing {target}", f"{name}; nothing written" if name else "nothing written"
    )


@contextlib.contextmanager
def writing(target: str | os.PathLike) -> Iterator[None]:
    """Turn an OS error inside the block (a full disk, a quota, a read-only file system) into
    :func:`write_error`'s one line; the writers' own cleanup (staging folder, temporary file)
    has run by then."""
    try:
        yield
    except OutputError:
        raise
    except OSError as e:
        raise write_error(e, target) from None


def new_folders(path: str | os.PathLike) -> list[Path]:
    """The folders that creating ``path`` (a folder) would make, deepest first: what a failed
    run removes again (:func:`remove_folders`)."""
    made = []
    d = Path(path).absolute()
    while not d.exists() and d != d.parent:
        made.append(d)
        d = d.parent
    return made


def remove_folders(made: Iterable[Path]) -> None:
    """Remove the folders of :func:`new_folders`, deepest first, each if it is empty."""
    for d in made:
        with contextlib.suppress(OSError):
            d.rmdir()


def check_writable(paths: Iterable[str | os.PathLike], *, overwrite: bool) -> None:
    """Fail early if any of ``paths`` cannot be written.

    Parameters
    ----------
    paths : iterable of path-like
        Every output the run will write.
    overwrite : bool
        Whether existing files may be replaced.

    Raises
    ------
    OutputError
        A path exists and ``overwrite`` is False (all such files are named, at most five), a path
        is an existing folder, or the nearest existing parent folder is not writable.
    """
    existing = []
    for p in map(Path, paths):
        if p.is_dir():
            raise OutputError("output path is a folder", str(p))
        if p.exists() and not overwrite:
            existing.append(p)
        parent = p.parent
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
        if not parent.is_dir():
            raise OutputError("output folder is not a folder", str(parent))
        if not os.access(parent, os.W_OK | os.X_OK):
            raise OutputError("output folder is not writable", str(parent))
    if len(existing) == 1:
        raise _exists_error(existing[0])
    if existing:
        names = ", ".join(p.name for p in existing[:5]) + (", ..." if len(existing) > 5 else "")
        raise OutputError(
            f"{len(existing)} output files exist ({names}); use --overwrite to replace them",
            str(existing[0].parent),
        )


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it into place when the block succeeds.

    Parameters
    ----------
    path : path-like
        The final output file. Missing parent folders are created.
    overwrite : bool, default False
        Replace an existing ``path``.

    Yields
    ------
    Path
        An (empty, existing) temporary file in the same folder, named ``.<name>.<random>.tmp``.
        Write it completely inside the ``with`` block. Its suffix is not the target's, so
        writers that infer a format from the suffix must be told it (``savefig(format="png")``).

    Raises
    ------
    OutputError
        ``path`` exists and ``overwrite`` is False (checked before and again at the rename), or the
        folder cannot be written.

    Notes
    -----
    1. The temporary file is created in the target's folder, so the final rename stays on one
       file system and is atomic (POSIX ``rename``).
    2. Without ``overwrite`` the temporary file is *hard-linked* to the target name, which fails
       if the target appeared meanwhile (no race); file systems without hard links fall back to
       a checked ``os.replace``.
    3. On any exception inside the block the temporary file is removed and the exception
       propagates; the target is untouched.
    """
    target = Path(path)
    if target.is_dir():
        raise OutputError("output path is a folder", str(target))
    if target.exists() and not overwrite:
        raise _exists_error(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as e:
        raise OutputError(f"cannot write output folder: {e.strerror or e}", str(target.parent)) from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.chmod(tmp, _file_mode())
        if overwrite:
            os.replace(tmp, target)
        else:
            try:
                os.link(tmp, target)
            except FileExistsError:
                raise _exists_error(target) from None
            except OSError:  # no hard links here (some network / FAT file systems)
                if target.exists():
                    raise _exists_error(target) from None
                os.replace(tmp, target)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_bytes(path: str | os.PathLike, data: bytes, *, overwrite: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`); return the path. An OS
    error (a full disk) is one :class:`OutputError` line (:func:`writing`); ``path`` is untouched."""
    with writing(path), atomic_path(path, overwrite=overwrite) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)


def write_text(path: str | os.PathLike, text: str, *, overwrite: bool = False) -> Path:
    """Write ``text`` (UTF-8, ``\\n`` line ends kept as given) to ``path`` atomically."""
    return write_bytes(path, text.encode("utf-8"), overwrite=overwrite)


@contextlib.contextmanager
def staged_folder(out_dir: str | os.PathLike) -> Iterator[Path]:
    """Yield a new staging folder inside ``out_dir`` (``.fm2plan-<random>``); remove it, with
    whatever is left in it, when the block ends (after :func:`commit`, or on an error).

    It is inside the output folder so that :func:`commit` renames within one file system.
    """
    with writing(out_dir):
        stage = Path(tempfile.mkdtemp(prefix=".fm2plan-", dir=out_dir))
    try:
        yield stage
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def commit(
    stage: str | os.PathLike, out_dir: str | os.PathLike, names: Iterable[str], *, undo: Undo | None = None
) -> list[Path]:
    """Move the files ``names`` from ``stage`` into ``out_dir`` (``os.replace``, atomic per
    file), once every one of them is there.

    Parameters
    ----------
    undo : Undo, optional
        The operation this commit is one step of (:func:`transaction`): a file replaced is kept
        there until the operation ends, so that a later step's failure puts it back.

    Returns
    -------
    list of Path
        The files in ``out_dir``, in the order of ``names``.

    Raises
    ------
    OutputError
        A file of ``names`` was not rendered into ``stage`` (nothing is moved then).
    """
    stage, out_dir, names = Path(stage), Path(out_dir), list(names)
    missing = [n for n in names if not (stage / n).exists()]
    if missing:
        raise OutputError(f"internal: {missing[0]} was not rendered", str(out_dir))
    written = []
    with _no_interrupt():  # all of them or none: a Ctrl-C waits until the last is in place
        for n in names:
            if undo is not None:
                undo.keep(out_dir / n)
            os.replace(stage / n, out_dir / n)
            written.append(out_dir / n)
    return written


def remove(path: Path, *, undo: Undo | None = None) -> None:
    """Remove the file ``path`` (an older output this run replaces by none); with ``undo``, kept
    until the operation ends (:func:`transaction`)."""
    if undo is None:
        path.unlink()
    else:
        undo.keep(path)


class Undo:
    """The files an operation of several commits (a several-team run: each team's folder, then
    the top level) has put in place, and the ones it replaced, kept aside in a folder of their
    own until the operation ends (:func:`transaction`)."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.folder: Path | None = None
        self.done: list[tuple[Path, Path | None]] = []  # (target, the file it replaced, kept)

    def keep(self, target: Path) -> None:
        """Note that ``target`` is about to be put in place; keep the file it replaces."""
        target = Path(target)
        old = None
        if target.exists():
            if self.folder is None:
                self.folder = Path(tempfile.mkdtemp(prefix=".fm2plan-undo-", dir=self.root))
            old = self.folder / str(len(self.done))
            os.link(target, old)  # same file system (inside the output folder): no copy
        self.done.append((target, old))

    def rollback(self) -> None:
        """Put every replaced file back and remove every new one, the last first."""
        with _no_interrupt():
            for target, old in reversed(self.done):
                with contextlib.suppress(OSError):
                    if old is not None:
                        os.replace(old, target)
                    else:
                        target.unlink()
        self.done.clear()

    def close(self) -> None:
        if self.folder is not None:
            shutil.rmtree(self.folder, ignore_errors=True)
            self.folder = None


@contextlib.contextmanager
def transaction(root: str | os.PathLike) -> Iterator[Undo]:
    """An operation of several commits into ``root`` (a folder, existing) that is done whole
    or not at all: on any error (or an interrupt) inside the block the files it committed are
    removed and the ones they replaced put back; the folders it made are the caller's to
    remove (:func:`new_folders`)."""
    undo = Undo(Path(root))
    try:
        yield undo
    except BaseException:
        undo.rollback()
        raise
    finally:
        undo.close()


@contextlib.contextmanager
def _no_interrupt() -> Iterator[None]:
    """Hold SIGINT back (POSIX, the calling thread) inside the block; it is delivered after."""
    import signal

    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
