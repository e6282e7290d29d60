"""Writing what a command produces without destroying what the user had.

Every command that writes a file goes through `check_output` (before any work: the path is a new
file or a regular file that is none of the inputs, with the expected extension, in a folder that
exists or can be made: `check_parent`) and `atomic_write` (the bytes go to a hidden file beside
the target, which replaces the target only once complete; on any failure, a signal included,
nothing is left behind; an existing target keeps its permissions). Like `np.save` and git, a replaced file is never a
partial one. A folder of several files (a set of recordings) is written the same way, whole or
not at all (`atomic_folder`).

**Missing folders are made, as `mkdir -p` would** (`-o rec/s1` in a fresh checkout makes `rec`),
when the output is written, so a run refused or failed before it leaves no empty folder behind.
Refused, as typos rather than folders to make: a path through an existing file
(`-o out.json/x.json`), and a missing folder at the top of the file system (`/no/such/x.json`).
"""
import contextlib
import os
import shutil
import signal
import stat
import tempfile

from warpfrs.errors import InputError


def check_output(path: str, flag: str, suffix: str = None, inputs=()) -> str:
    """`path` if a command may write there, else InputError naming `flag` (e.g. "-o", "--json").

    Refused: a folder that cannot be made or written in (`check_parent`), a suffix other than
    `suffix`, an existing path that is not a regular file (a folder, a FIFO, a device, a symlink),
    and a path that is one of `inputs` (files or folders the command reads)."""
    if not isinstance(path, str) or not path:
        raise InputError(f"{flag}: expected a file name")
    if suffix is not None and not path.endswith(suffix):
        raise InputError(f"{flag} {path}: expected a {suffix} file")
    check_parent(path, flag)
    if os.path.islink(path):
        raise InputError(f"{flag} {path}: is a symbolic link; name the file itself")
    if os.path.exists(path) and not os.path.isfile(path):
        raise InputError(f"{flag} {path}: exists and is not a regular file")
    for source in inputs:
        if source is not None and os.path.exists(source) and os.path.exists(path) and os.path.samefile(source, path):
            raise InputError(f"{flag} {path}: is one of the inputs")
    return path


def check_parent(path: str, flag: str) -> str:
    """The folder of `path`, existing or to be made with its missing parents (`make_parent`);
    InputError naming `flag` when the nearest existing part of it is not a folder, is the root of
    the file system (the module docstring), or takes no new entry: a hidden temporary entry, what
    `atomic_write` will need, is made there and removed now, so that a read-only folder or
    `/proc` fails before the work, not after it."""
    folder = os.path.dirname(os.path.abspath(path))
    existing = folder
    while not os.path.lexists(existing):
        existing = os.path.dirname(existing)
    if not os.path.isdir(existing):
        raise InputError(f"{flag} {path}: {existing} is not a folder")
    if existing != folder and os.path.dirname(existing) == existing:
        raise InputError(f"{flag}: folder {folder} does not exist, nor its first part under {existing}")
    try:
        probe = tempfile.mkdtemp(dir=existing, prefix=f".{os.path.basename(path)}.", suffix=".part")
    except OSError as exc:
        raise InputError(f"{flag} {path}: cannot write in {existing} ({exc.strerror})") from None
    os.rmdir(probe)
    return folder


def make_parent(path: str) -> str:
    """The folder of `path`, made with its missing parents (the rule of `check_parent`)."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    return folder


@contextlib.contextmanager
def atomic_write(path: str, mode: str = "wb"):
    """Open a hidden temporary file beside `path` for writing; on success it replaces `path`
    (keeping an existing file's permissions), on failure or SIGTERM it is removed.

    Yields the open file object."""
    folder = make_parent(path)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{os.path.basename(path)}.", suffix=".part")
    previous = _terminate_as_interrupt()
    try:
        with os.fdopen(fd, mode) as fh:
            yield fh
        if os.path.isfile(path):
            os.chmod(tmp, stat.S_IMODE(os.stat(path).st_mode))
        else:
            os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    finally:
        _restore(previous)


@contextlib.contextmanager
def atomic_folder(path: str, carry=lambda name: False):
    """A hidden temporary folder beside `path` to fill; on success it takes the place of `path`
    (an existing folder's entries for which `carry(name)` holds are moved into it first, and its
    permissions kept), on failure or SIGTERM it is removed and `path` is left as it was.

    Yields the temporary folder's path. Two renames replace an existing folder: between them
    (microseconds) `path` is absent, its old content in a hidden `.NAME.*.old` beside it."""
    parent, name = make_parent(path), os.path.basename(os.path.abspath(path))
    tmp = tempfile.mkdtemp(dir=parent, prefix=f".{name}.", suffix=".part")
    previous = _terminate_as_interrupt()
    try:
        yield tmp
        if not os.path.isdir(path):
            os.chmod(tmp, 0o777 & ~_umask())
            os.rename(tmp, path)
            return
        os.chmod(tmp, stat.S_IMODE(os.stat(path).st_mode))
        old = tempfile.mkdtemp(dir=parent, prefix=f".{name}.", suffix=".old")
        os.rename(path, old)
        kept = [entry for entry in os.listdir(old) if carry(entry)]
        try:
            for entry in kept:
                os.rename(os.path.join(old, entry), os.path.join(tmp, entry))
            os.rename(tmp, path)
        except BaseException:
            for entry in kept:
                with contextlib.suppress(FileNotFoundError):
                    os.rename(os.path.join(tmp, entry), os.path.join(old, entry))
            os.rename(old, path)
            raise
        shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        _restore(previous)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _terminate_as_interrupt():
    """While a file is written, SIGTERM raises KeyboardInterrupt so the cleanup runs (main thread
    only; elsewhere the handler is left alone). Returns the handler to restore."""
    try:
        return signal.signal(signal.SIGTERM, _raise_interrupt)
    except ValueError:  # not the main thread
        return None


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def _restore(previous) -> None:
    if previous is not None:
        signal.signal(signal.SIGTERM, previous)
