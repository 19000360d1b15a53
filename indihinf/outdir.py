"""Output folders: checked before anything is computed, and replaced in one step when a result is complete.

A command builds its result in a scratch folder beside ``--out`` and swaps it in with one rename (on Linux an
atomic exchange of the two folders, ``renameat2(RENAME_EXCHANGE)``), so that a failure, or a kill at any
moment, leaves ``--out`` holding either the previous result or the new one, never a mixture. Entries of the
old folder that the command does not write (a user's files) are hard-linked into the new folder before the
swap: they are never deleted. A kill can leave a hidden scratch folder ``.<name>.new-<pid>-*`` beside
``--out``; the next write to that folder removes it.
"""

from __future__ import annotations

import ctypes
import errno
import os
import shutil
import sys
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from indihinf.errors import InputError

_AT_FDCWD, _RENAME_EXCHANGE = -100, 2


def check_out_folder(out: Path, option: str = "--out") -> Path:
    """Refuse an output folder that cannot take a result, before any computation.

    Parameters
    ----------
    out : Path
        The folder a command will write (it may not exist yet).
    option : str
        The option that named it, for the message.

    Returns
    -------
    Path
        ``out``, unchanged.

    Raises
    ------
    InputError
        ``out`` is a file, a filesystem root, the home folder, the current folder or one that holds it (the
        swap would move it away under the user), or it lies where this user cannot write.
    """
    out = Path(out)
    resolved = out.resolve()
    cwd = Path.cwd().resolve()
    root = resolved == Path(resolved.anchor)
    try:
        home = Path.home().resolve()
    except (RuntimeError, KeyError):  # no home folder known (HOME unset, no passwd entry)
        home = None
    if root or resolved == home:
        what = "a filesystem root" if root else "the home folder"
        raise InputError(f"{option} {out}: is {what}; give a folder for this result (e.g. results/<name>)")
    if resolved == cwd or resolved in cwd.parents:
        raise InputError(f"{option} {out}: is the current folder or holds it; give a folder for this result "
                         f"(e.g. results/<name>)")
    if out.exists() and not out.is_dir():
        raise InputError(f"{option} {out}: is a file, not a folder")
    existing = resolved.parent
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise InputError(f"{option} {out}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise InputError(f"{option} {out}: cannot write in {existing} (permission denied)")
    return out


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _exchange(a: Path, b: Path) -> bool:
    """Swap folders ``a`` and ``b`` atomically; False where the system cannot (then nothing happened)."""
    if not sys.platform.startswith("linux"):
        return False
    renameat2 = getattr(ctypes.CDLL(None, use_errno=True), "renameat2", None)
    if renameat2 is None:
        return False
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _link_or_copy(src: str, dst: str) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def _carry_over(old: Path, new: Path, owned: Iterable[str] | None) -> None:
    """Hard-link into ``new`` every entry of ``old`` that is not the command's own (``owned`` names; None:
    every entry is the command's) and that ``new`` does not hold."""
    if owned is None:
        return
    owned = set(owned)
    for entry in old.iterdir():
        target = new / entry.name
        if entry.name in owned or target.exists() or target.is_symlink():
            continue
        if entry.is_symlink():
            os.symlink(os.readlink(entry), target)
        elif entry.is_dir():
            shutil.copytree(entry, target, symlinks=True, copy_function=_link_or_copy)
        else:
            _link_or_copy(str(entry), str(target))


def _remove_stale_scratch(out: Path) -> None:
    """Scratch folders of earlier writers of ``out`` that were killed (their process is gone)."""
    for scratch in out.parent.glob(f".{out.name}.new-*"):
        pid = scratch.name.removeprefix(f".{out.name}.new-").split("-", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(scratch, ignore_errors=True)
        except PermissionError:
            pass  # alive, another user's


def replace_folder(new: Path, out: Path, owned: Iterable[str] | None = None) -> None:
    """Make the complete folder ``new`` the folder ``out`` in one step.

    Parameters
    ----------
    new : Path
        The new result, a folder beside ``out`` (same filesystem); it is gone afterwards.
    out : Path
        The folder to replace (it may not exist).
    owned : iterable of str, optional
        Names of the entries of ``out`` that the command writes: the others are kept (hard-linked into the
        new folder). None: every entry of ``out`` is the command's.
    """
    new, out = Path(new), Path(out)
    if not out.exists():
        os.rename(new, out)
        return
    _carry_over(out, new, owned)
    if _exchange(new, out):
        old = new
    else:  # two renames: a kill between them leaves the previous result in the hidden folder
        old = out.with_name(f".{out.name}.new-{os.getpid()}-old")
        os.rename(out, old)
        os.rename(new, out)
    if owned is not None:
        _carry_over(old, out, owned)  # an entry created in out while the result was carried over
    shutil.rmtree(old, ignore_errors=True)


@contextmanager
def atomic_folder(out: Path, owned: Iterable[str] | None = None, option: str = "--out") -> Iterator[Path]:
    """A scratch folder to write a result into; on success it replaces ``out`` (``replace_folder``).

    On an error the scratch folder is removed and ``out`` is untouched; an ``OSError`` (read-only target, disk
    full) becomes an ``InputError`` naming the path.

    Parameters
    ----------
    out : Path
        The output folder.
    owned : iterable of str, optional
        The entries of ``out`` the command writes (see ``replace_folder``).
    option : str
        The option that named ``out``, for messages.

    Yields
    ------
    Path
        An empty folder beside ``out``.
    """
    out = Path(out)
    if out.is_symlink():  # replace the folder it points to, not the link
        out = out.resolve()
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        _remove_stale_scratch(out)
        scratch = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.new-{os.getpid()}-"))
        os.chmod(scratch, out.stat().st_mode if out.is_dir() else 0o777 & ~_umask())  # mkdtemp makes it 0700
    except OSError as exc:
        raise InputError(f"{option} {out}: cannot write there ({exc.strerror or exc})") from None
    try:
        yield scratch
        replace_folder(scratch, out, owned)
    except OSError as exc:
        where = str(exc.filename or out).replace(str(scratch), str(out))
        raise InputError(f"{option} {out}: cannot write {where} ({exc.strerror or exc})") from None
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
