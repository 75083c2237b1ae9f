#!/usr/bin/env python3
"""Copy the brick's part of ev3bike to an EV3 running ev3dev-stretch, over ssh.

    python3 deploy/deploy.py [--host robot@ev3dev.local] [--dest /home/robot/ev3bike]
                             [--no-apt] [--dry-run] [--bundle-dir DIR] [--ssh ssh]

What it does (``--dry-run`` prints the commands instead; the unpack command reads the bundle's
tar file, a temporary one unless ``--bundle-dir DIR`` keeps the bundle in ``DIR`` and the tar
beside it as ``DIR.tar``, so that the printed commands can be run by hand):

1. builds a bundle of only the files the brick runs: ``ev3bike/__init__.py``,
   ``errors.py``, ``__main__.py``, ``onboard/``, ``hal/``, ``gains/`` and a Brickman launcher
   ``ev3bike-ride.py`` (``#!/usr/bin/env python3``, executable, LF line ends);
   no PC module (physics, design, sim, lab, view, testing) goes;
2. on the brick: saves the current ``gains/`` as ``gains.bak-<date>`` (hand
   edits survive), replaces ``ev3bike/`` and ``gains/``, unpacks the bundle (one
   ssh connection, a tar stream: modes are kept) and keeps ``logs/``;
3. installs ``python3-yaml`` with apt unless it is there (``--no-apt`` skips):
   stretch has moved to ``archive.debian.org``, so the old ``debian.org``
   stretch lines of ``/etc/apt/sources.list`` are commented out (a backup is
   kept) and ``deb http://archive.debian.org/debian stretch main contrib
   non-free`` is added (Debian moves a release out of its mirrors to the archive
   when its long-term support ends: stretch in 2022); sudo asks for
   the password on the terminal;
4. checks that the brick's Python 3.5 imports the runtime (``python3 -m
   ev3bike --version``);
5. reminds you to change the ``robot`` user's default password ``maker``.

Runs on the PC (any Python 3). Nothing here is imported by ev3bike.
"""
import argparse
import os
import shlex
import shutil
import stat
import subprocess
import sys
import tarfile
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: The brick's files, relative to the repository (directories: their *.py / *.yaml files, with
#: their subfolders': ``onboard/laws/``).
BRICK_FILES = (
    "ev3bike/__init__.py",
    "ev3bike/errors.py",
    "ev3bike/__main__.py",
)
BRICK_DIRS = (("ev3bike/onboard", ".py"), ("ev3bike/hal", ".py"), ("gains", ".yaml"))

LAUNCHER = "ev3bike-ride.py"
LAUNCHER_TEXT = '''#!/usr/bin/env python3
"""Ride the ev3bike (Brickman launcher): calibrate -> run -> stop, then the centre button rides again.

Logs go to logs/ next to this file; the gains file is gains/default.yaml.
While it runs it holds the buttons (Brickman and brickrun's stop button do not see them): Back
stops a ride cleanly (kickstand down, motors off, log closed), and between rides ends the program.
"""
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
os.chdir(HERE)      # logs/ and gains/ beside this file, however it was started

from ev3bike.onboard.main import main  # noqa: E402

sys.exit(main())
'''

ARCHIVE_LINE = "deb http://archive.debian.org/debian stretch main contrib non-free"
DEFAULT_HOST = "robot@ev3dev.local"
DEFAULT_DEST = "/home/robot/ev3bike"


def brick_files(repo=REPO):
    """The repository-relative paths that go to the brick, sorted."""
    files = list(BRICK_FILES)
    for folder, ext in BRICK_DIRS:
        for here, dirs, names in os.walk(os.path.join(repo, folder)):
            dirs[:] = [d for d in dirs if d != "__pycache__"]
            rel = os.path.relpath(here, repo).replace(os.sep, "/")
            files.extend(rel + "/" + name for name in names if name.endswith(ext))
    return sorted(files)


def _lf(data):
    return data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")


def build_bundle(out_dir, repo=REPO):
    """Write the bundle into ``out_dir`` (created, or empty); return its relative file list."""
    if os.path.isdir(out_dir) and os.listdir(out_dir):
        raise ValueError("%s exists and is not empty" % out_dir)
    if not os.path.isdir(out_dir):
        os.makedirs(out_dir)
    written = []
    for rel in brick_files(repo):
        with open(os.path.join(repo, rel), "rb") as f:
            data = _lf(f.read())
        dest = os.path.join(out_dir, rel)
        if not os.path.isdir(os.path.dirname(dest)):
            os.makedirs(os.path.dirname(dest))
        with open(dest, "wb") as f:
            f.write(data)
        os.chmod(dest, 0o644)
        written.append(rel)
    launcher = os.path.join(out_dir, LAUNCHER)
    with open(launcher, "wb") as f:
        f.write(LAUNCHER_TEXT.encode("ascii"))
    os.chmod(launcher, 0o755)
    written.append(LAUNCHER)
    return sorted(written)


def write_tar(bundle_dir, tar_path):
    """The bundle as a tar file (modes kept, owner root-neutral)."""
    def clean(info):
        info.uid = info.gid = 0
        info.uname = info.gname = ""
        return info
    with tarfile.open(tar_path, "w") as tar:
        for name in sorted(os.listdir(bundle_dir)):
            tar.add(os.path.join(bundle_dir, name), arcname=name, filter=clean)


def bundle_tar_path(bundle_dir):
    """Where ``--bundle-dir DIR`` keeps the bundle's tar file: ``DIR.tar``, beside the folder (not in the bundle)."""
    return os.path.abspath(bundle_dir) + ".tar"


def remote_commands(dest, apt=True):
    """The shell commands run on the brick, in order: (what, command)."""
    q = shlex.quote(dest)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    steps = [
        ("prepare %s (old gains kept as gains.bak-%s)" % (dest, stamp),
         "mkdir -p {d} && cd {d} && if [ -d gains ]; then cp -a gains gains.bak-{s}; fi && "
         "rm -rf ev3bike gains".format(d=q, s=stamp)),
        ("unpack the bundle", "tar -C {d} -xf - && chmod +x {d}/{l}".format(d=q, l=LAUNCHER)),
    ]
    if apt:
        sources = "/etc/apt/sources.list"
        src = "/etc/apt/sources.list"
        line = shlex.quote(ARCHIVE_LINE)
        # Comment out the dead debian.org stretch lines (not the archive's, not ev3dev's), add the archive.
        sed = r"sudo sed -i -e '/archive\.debian\.org/! s|^\(deb .*debian\.org/.* stretch.*\)|# \1|' " + src
        steps.append(("install python3-yaml (stretch: archive.debian.org)",
                      "dpkg -s python3-yaml >/dev/null 2>&1 || { "
                      + "sudo cp -n %s %s.ev3bike-bak && " % (src, src)
                      + sed + " && "
                      + "{ grep -qF %s %s || echo %s | sudo tee -a %s >/dev/null; } && " % (line, src, line, src)
                      + "sudo apt-get -o Acquire::Check-Valid-Until=false update && "
                      + "sudo apt-get install -y python3-yaml; }"))
    steps.append(("check the runtime imports on the brick",
                  "cd {d} && python3 -m ev3bike --version".format(d=q)))
    return steps


def ssh_argv(ssh, host, command, tty=False):
    return shlex.split(ssh) + (["-t"] if tty else []) + [host, command]


PASSWORD_NOTICE = (
    "Change the brick's default password now: the ev3dev image ships user 'robot' with password 'maker',\n"
    "known to everyone on your network.  Run:  ssh {host} passwd")


def main(argv=None):
    parser = argparse.ArgumentParser(prog="deploy/deploy.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--host", default=DEFAULT_HOST, help="ssh destination (default %(default)s)")
    parser.add_argument("--dest", default=DEFAULT_DEST, help="directory on the brick (default %(default)s)")
    parser.add_argument("--ssh", default="ssh", help="ssh command (default %(default)s)")
    parser.add_argument("--no-apt", action="store_true", help="do not install python3-yaml")
    parser.add_argument("--dry-run", action="store_true", help="print the commands, run nothing remote")
    parser.add_argument("--bundle-dir", metavar="DIR",
                        help="build the bundle in DIR and its tar file as DIR.tar (both kept: the printed "
                             "unpack command reads it) instead of a temporary directory")
    args = parser.parse_args(argv)
    if args.bundle_dir and os.path.exists(args.bundle_dir) and not (
            os.path.isdir(args.bundle_dir) and not os.listdir(args.bundle_dir)):
        sys.stderr.write("deploy: error: --bundle-dir %s: exists and is not an empty folder; give a new one "
                         "(the bundle is written afresh)\n" % args.bundle_dir)
        return 2
    kept_tar = bundle_tar_path(args.bundle_dir) if args.bundle_dir else None
    if kept_tar and os.path.exists(kept_tar):
        sys.stderr.write("deploy: error: --bundle-dir %s: %s exists; give a new folder (the bundle's tar is "
                         "written afresh beside it)\n" % (args.bundle_dir, kept_tar))
        return 2

    tmp = tempfile.mkdtemp(prefix="ev3bike-deploy-")
    try:
        bundle = args.bundle_dir or os.path.join(tmp, "bundle")
        files = build_bundle(bundle)
        tar_path = kept_tar or os.path.join(tmp, "bundle.tar")
        write_tar(bundle, tar_path)
        print("bundle: %d files in %s" % (len(files), bundle))
        for rel in files:
            print("  " + rel)
        steps = remote_commands(args.dest, apt=not args.no_apt)
        for what, command in steps:
            tty = command.find("sudo") >= 0
            argv_ = ssh_argv(args.ssh, args.host, command, tty=tty)
            shown = " ".join(shlex.quote(a) for a in argv_)
            heading = what
            if what == "unpack the bundle":
                shown += " < " + shlex.quote(tar_path)
                if args.dry_run and not kept_tar:
                    heading += (" (that tar file is temporary, removed as deploy.py ends: --bundle-dir DIR "
                                "keeps it as DIR.tar)")
            print("\n# %s\n%s" % (heading, shown))
            if args.dry_run:
                continue
            if what == "unpack the bundle":
                with open(tar_path, "rb") as f:
                    rc = subprocess.call(argv_, stdin=f)
            else:
                rc = subprocess.call(argv_)
            if rc != 0:
                print("deploy: step failed (exit %d): %s" % (rc, what), file=sys.stderr)
                return 1
        print("\n" + ("(dry run: nothing was copied)\n" if args.dry_run else "deployed.\n"))
        print("On the brick: Brickman > File Browser > %s > %s, or over ssh: cd %s && python3 -m ev3bike"
              % (os.path.basename(args.dest.rstrip("/")), LAUNCHER, args.dest))
        print(PASSWORD_NOTICE.format(host=args.host))
        return 0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
