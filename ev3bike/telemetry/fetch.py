"""``ev3bike fetch``: copy the brick's new ride logs to the PC's ``logs/``, never overwriting one.

Two ssh commands (as ``deploy/deploy.py`` uses ssh: ``--ssh`` replaces the
program, a key or ``ControlMaster`` saves the password prompts):

1. list ``<dest>/logs/*.csv`` on the brick with each file's size;
2. one ``tar`` stream of the logs the PC lacks.

A log is *new* when ``logs/`` has no file of its name. A file of that name
with the same size is the same log (skipped); with another size (a ride that
was still being written at the last fetch, or another brick's log of the same
second) the brick's is saved beside it as ``<name>.fetched-N.csv`` and said
so, unless one of those has its size already: a file on the PC is never replaced. Each file is created with ``O_EXCL``
under its final name from the stream's bytes; names the listing did not give,
or that are not plain ``*.csv`` names, are refused.
"""
import os
import re
import shlex
import subprocess
import tarfile

from ev3bike.errors import UserError

DEFAULT_HOST = "robot@ev3dev.local"
DEFAULT_DEST = "/home/robot/ev3bike"
#: What a brick's log may be called (docs/log.md): no path, no shell metacharacters.
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*\.csv$")


def ssh_argv(ssh, host, command):
    return shlex.split(ssh) + [host, command]


def list_command(dest):
    logs = shlex.quote(dest.rstrip("/") + "/logs")
    # "none" when the brick has no logs/ yet; one "<bytes> <name>" line per log
    return ("cd %s 2>/dev/null || { echo none; exit 0; }; for f in *.csv; do "
            "[ -f \"$f\" ] && echo \"$(wc -c < \"$f\") $f\"; done; exit 0" % logs)


def tar_command(dest, names):
    return "cd %s && tar -cf - -- %s" % (shlex.quote(dest.rstrip("/") + "/logs"),
                                         " ".join(shlex.quote(n) for n in names))


def parse_listing(text):
    """``{name: size}`` from the brick's listing (lines that are not ``<bytes> <name>.csv`` are skipped)."""
    found = {}
    for line in text.splitlines():
        size, _, name = line.strip().partition(" ")
        if size.isdigit() and NAME.match(name):
            found[name] = int(size)
    return found


def plan(remote, log_dir):
    """``[(remote name, local path, note)]`` of what to copy; local files are looked at, never touched."""
    todo = []
    for name in sorted(remote):
        here = os.path.join(log_dir, name)
        if not os.path.exists(here):
            todo.append((name, here, None))
            continue
        if os.path.getsize(here) == remote[name]:
            continue
        stem = name[:-4]
        n = 2
        same = False
        while os.path.exists(os.path.join(log_dir, "%s.fetched-%d.csv" % (stem, n))):
            same = same or os.path.getsize(os.path.join(log_dir, "%s.fetched-%d.csv" % (stem, n))) == remote[name]
            n += 1
        if same:
            continue        # fetched beside it before
        alt = os.path.join(log_dir, "%s.fetched-%d.csv" % (stem, n))
        todo.append((name, alt, "%s here has %d bytes, the brick's %d: kept, the brick's saved as %s"
                     % (here, os.path.getsize(here), remote[name], os.path.basename(alt))))
    return todo


def _run(argv, what, **kw):
    try:
        return subprocess.run(argv, **kw)
    except FileNotFoundError:
        raise UserError("--ssh %s: no such program" % argv[0])
    except subprocess.TimeoutExpired:
        raise UserError("%s: the brick did not answer in time" % what)


def fetch(host=DEFAULT_HOST, dest=DEFAULT_DEST, log_dir="logs", ssh="ssh", timeout=600, say=print):
    """Copy the brick's new logs into ``log_dir``; returns the list of local paths written."""
    listing = _run(ssh_argv(ssh, host, list_command(dest)), "listing the logs", stdout=subprocess.PIPE,
                   timeout=timeout)
    if listing.returncode != 0:
        raise UserError("ssh %s: listing %s/logs failed (exit %d)" % (host, dest, listing.returncode))
    text = listing.stdout.decode("utf-8", "replace")
    remote = parse_listing(text)
    if not remote:
        say("no logs on %s in %s/logs" % (host, dest))
        return []
    todo = plan(remote, log_dir)
    if not todo:
        say("%d logs on the brick, all already in %s" % (len(remote), log_dir))
        return []
    if not os.path.isdir(log_dir):
        os.makedirs(log_dir)
    wanted = dict((name, (path, note)) for name, path, note in todo)
    proc = subprocess.Popen(ssh_argv(ssh, host, tar_command(dest, sorted(wanted))), stdout=subprocess.PIPE)
    written = []
    try:
        with tarfile.open(fileobj=proc.stdout, mode="r|") as tar:
            for member in tar:
                if member.name not in wanted or not member.isfile():
                    raise UserError("the brick's archive holds %r, which was not asked for" % member.name)
                path, note = wanted.pop(member.name)
                data = tar.extractfile(member).read()
                try:
                    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
                except FileExistsError:
                    raise UserError("%s appeared while fetching; left as it is, run fetch again" % path)
                try:
                    view = memoryview(data)
                    while view:
                        view = view[os.write(fd, view):]
                finally:
                    os.close(fd)
                written.append(path)
                say("%s -> %s (%d bytes)%s" % (member.name, path, len(data), "; " + note if note else ""))
        # tar pads its archive to whole 10 KiB records after the end-of-archive blocks the reader
        # stops at: read them too, or a tar still writing them dies of SIGPIPE (exit 141)
        while proc.stdout.read(65536):
            pass
    except tarfile.ReadError as exc:
        raise UserError("ssh %s: the logs did not arrive as a tar stream (%s)" % (host, exc))
    finally:
        proc.stdout.close()
        rc = proc.wait(timeout=timeout)
    if rc != 0 or wanted:
        raise UserError("ssh %s: the copy stopped (exit %d); %d of %d logs copied, missing: %s"
                        % (host, rc, len(written), len(todo), ", ".join(sorted(wanted)) or "none"))
    return written
