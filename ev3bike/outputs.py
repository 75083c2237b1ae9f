"""One rule for every file a PC command writes (docs/outputs.md).

A command names its outputs and its inputs; :func:`check_outputs` refuses, in
one line and before anything is written:

* an output that is one of the command's own inputs (the same file, however
  reached: another spelling, a symlink, a hard link; compared with
  :func:`os.path.samefile`), ``--force`` or not;
* an output that is a ride log (its first line is the ``# ev3bike-log/``
  header): a log is a record of a ride and cannot be made again, ``--force``
  or not;
* an output that is a directory (for a file) or a file (for a folder);
* an output that exists, unless ``force`` or ``replaces(path)`` says the
  existing file is of the kind the command regenerates from its inputs
  (:func:`is_gains_file` for design's ``--out``, :func:`is_png` for a plot,
  :func:`is_replay`, :func:`is_report`; never a model file, which holds a fit).

:func:`write_text` and :func:`atomic_path` then write atomically: to a
temporary file beside the target, renamed over it only once complete, so a
crash or a full disk never leaves half a file where the user's was. Parent
folders are made as needed.
"""
import contextlib
import os
import tempfile

from ev3bike.errors import UserError

#: The first line of every ride log (ev3bike/onboard/log.py writes ``# ev3bike-log/1``).
LOG_MAGIC = b"# ev3bike-log/"
_BOM = b"\xef\xbb\xbf"


def _first_bytes(path, n=64):
    try:
        with open(path, "rb") as f:
            return f.read(n)
    except OSError:
        return b""


def is_ride_log(path):
    """True if ``path`` is a file whose first line is a ride log's header."""
    head = _first_bytes(path)
    if head.startswith(_BOM):
        head = head[len(_BOM):]
    return head.startswith(LOG_MAGIC)


def is_gains_file(path):
    """True if ``path`` is a gains file written by ``ev3bike design`` (its first comment line)."""
    return _first_bytes(path, 40).startswith(b"# ev3bike gains file")


def is_png(path):
    """True if ``path`` is a PNG image (its 8-byte signature): a plot, regenerated from its inputs."""
    return _first_bytes(path, 8) == b"\x89PNG\r\n\x1a\n"


def is_replay(path):
    """True if ``path`` is a replay page ``ev3bike view`` wrote (its title, within the first 300 bytes)."""
    head = _first_bytes(path, 300)
    return head.startswith(b"<!DOCTYPE html>") and b"<title>ev3bike replay: " in head


def is_report(path):
    """True if ``path`` is a page ``ev3bike lab report`` wrote (its title, within the first 300 bytes)."""
    head = _first_bytes(path, 300)
    return head.startswith(b"<!DOCTYPE html>") and b"<title>Model lab report: " in head



def _same(a, b):
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def check_output(path, option="--out", inputs=(), force=False, replaces=None, folder=False):
    """Refuse ``path`` as an output (UserError, one line naming ``option``) by the rules above.

    ``inputs``: the command's input paths (None entries and names that are not
    files, such as ``lego``, are skipped); ``replaces(path)``: True when an
    existing file may be replaced without ``force`` (the command's documented
    regenerate rule); ``folder``: the output is a directory to write into.
    Returns the path to write (symlinks resolved, so a link's target is what
    gets replaced).
    """
    if not path or "\0" in str(path):
        raise UserError("%s: %r is not a file name" % (option, path))
    path = str(path)
    for given in inputs:
        if given and _same(path, str(given)):
            raise UserError("%s %s: that is one of this command's inputs (%s); choose another name"
                            % (option, path, given))
    if folder:
        if os.path.exists(path) and not os.path.isdir(path):
            raise UserError("%s %s: exists and is not a directory" % (option, path))
        return path
    if os.path.isdir(path):
        raise UserError("%s %s: is a directory; give a file name" % (option, path))
    if os.path.lexists(path):
        if is_ride_log(path):
            raise UserError("%s %s: is a ride log; a log is never overwritten, choose another name"
                            % (option, path))
        if not force and not (replaces is not None and replaces(path)):
            raise UserError("%s %s: exists; give --force to replace it, or another name" % (option, path))
    return os.path.realpath(path) if os.path.islink(path) else path


def check_outputs(paths, option="--out", inputs=(), force=False, replaces=None):
    """:func:`check_output` for each of ``paths`` (all checked before any is written)."""
    return [check_output(p, option, inputs, force, replaces) for p in paths]


def make_folder(path, option="--out"):
    """Make ``path`` (and its parents) as a folder; UserError in one line when that fails."""
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise UserError("%s %s: cannot make the directory: %s" % (option, path, exc.strerror or exc))
    if not os.path.isdir(path):
        raise UserError("%s %s: exists and is not a directory" % (option, path))


@contextlib.contextmanager
def atomic_path(path, option="--out"):
    """A temporary path beside ``path`` (same suffix) to write; renamed to ``path`` on success.

    On an exception the temporary file is removed and ``path`` is untouched.
    The parent folder is made first. OSError becomes one UserError line.
    """
    directory = os.path.dirname(os.path.abspath(path))
    make_folder(directory, option)
    base = os.path.basename(path)
    suffix = os.path.splitext(base)[1]
    try:
        fd, tmp = tempfile.mkstemp(prefix="." + base + ".", suffix=".tmp" + suffix, dir=directory)
        os.close(fd)
    except OSError as exc:
        raise UserError("%s %s: cannot write there: %s" % (option, path, exc.strerror or exc))
    done = False
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)     # mkstemp makes it 0600; these files are not secret
        os.replace(tmp, path)
        done = True
    except OSError as exc:
        raise UserError("%s %s: cannot write: %s" % (option, path, exc.strerror or exc))
    finally:
        if not done:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def write_text(path, text, option="--out"):
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_path`)."""
    with atomic_path(path, option) as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
    return path
