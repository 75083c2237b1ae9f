"""deploy/deploy.py: the bundle (brick files only, launcher), the commands, a deploy through a local 'ssh'."""
import ast
import os
import shlex
import stat
import subprocess
import sys
import tarfile

import pytest

from onboard_helpers import REPO, write_gains

sys.path.insert(0, os.path.join(REPO, "deploy"))
import deploy  # noqa: E402

PC_ONLY = ("ev3bike/physics", "ev3bike/design", "ev3bike/sim", "ev3bike/lab", "ev3bike/view",
           "ev3bike/testing", "ev3bike/cli.py")


@pytest.fixture
def bundle(tmp_path):
    out = str(tmp_path / "bundle")
    return out, deploy.build_bundle(out)


def _all_files(root):
    found = []
    for d, _, names in os.walk(root):
        for n in names:
            found.append(os.path.relpath(os.path.join(d, n), root).replace(os.sep, "/"))
    return sorted(found)


def test_the_bundle_holds_the_brick_files_and_nothing_else(bundle):
    out, files = bundle
    onboard = sorted(f for f in _all_files(os.path.join(REPO, "ev3bike"))
                     if f.startswith("onboard/") and f.endswith(".py"))
    onboard = ["ev3bike/" + f for f in onboard]
    assert "ev3bike/onboard/laws/lqr.py" in onboard          # with its subfolders
    gains = sorted("gains/" + n for n in os.listdir(os.path.join(REPO, "gains")) if n.endswith(".yaml"))
    expected = sorted(["ev3bike/__init__.py", "ev3bike/errors.py", "ev3bike/__main__.py",
                       "ev3bike/hal/__init__.py", "ev3bike/hal/interface.py", "ev3bike/hal/ev3.py",
                       "ev3bike-ride.py"] + onboard + gains)
    assert files == expected == _all_files(out)
    assert "gains/default.yaml" in files
    assert not [f for f in files if any(f.startswith(p) for p in PC_ONLY)]


def test_launcher_shebang_mode_and_line_ends(bundle):
    out, files = bundle
    path = os.path.join(out, deploy.LAUNCHER)
    with open(path, "rb") as f:
        data = f.read()
    assert data.startswith(b"#!/usr/bin/env python3\n")
    assert os.stat(path).st_mode & stat.S_IXUSR and os.stat(path).st_mode & stat.S_IXOTH
    for rel in files:
        with open(os.path.join(out, rel), "rb") as f:
            assert b"\r" not in f.read(), rel


def test_crlf_sources_arrive_with_lf(tmp_path):
    repo = tmp_path / "repo"
    for rel in deploy.BRICK_FILES + ("ev3bike/onboard/x.py", "ev3bike/hal/ev3.py", "gains/default.yaml"):
        p = repo / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(b"a = 1\r\nb = 2\r\n")
    files = deploy.build_bundle(str(tmp_path / "out"), repo=str(repo))
    for rel in files:
        assert b"\r" not in (tmp_path / "out" / rel).read_bytes()


def test_every_ev3bike_import_in_the_bundle_is_in_the_bundle(bundle):
    out, files = bundle
    modules = {f[:-3].replace("/", ".").replace(".__init__", "") for f in files if f.endswith(".py")}
    for rel in files:
        if not rel.endswith(".py"):
            continue
        with open(os.path.join(out, rel)) as f:
            tree = ast.parse(f.read())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module] + [node.module + "." + a.name for a in node.names]
            for name in names:
                if name.startswith("ev3bike") and name.split(".")[1:2] != []:
                    # "from ev3bike.onboard import motorstep" names a module or an attribute
                    assert name in modules or name.rsplit(".", 1)[0] in modules, (rel, name)
                assert not name.startswith(("numpy", "scipy", "filterpy", "matplotlib")), (rel, name)


def test_the_bundle_rides_by_itself_on_a_fake_sysfs_tree(bundle, tmp_path, gains_doc):
    """The launcher as Brickman starts it: the bundle's own code, logs next to it.

    Brickman runs a program in the program's own directory (since brickman 0.8.0,
    ev3dev/ev3dev issue 575); the default log directory is ``./logs``.
    """
    from ev3bike.testing.sysfs_kernel import build_tree
    out, files = bundle
    gains_doc["machine"].update(calibrate_s=0.5, time_limit_s=0.2)
    gains = write_gains(tmp_path / "g.yaml", gains_doc)
    root = str(tmp_path / "sys")
    build_tree(root, gains_doc["hardware"])
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, os.path.join(out, deploy.LAUNCHER), "--once", "--gains", gains,
                           "--sysfs-root", root], capture_output=True, text=True, env=env,
                          cwd=out, timeout=120)
    assert "stopped:" in proc.stdout, proc.stdout + proc.stderr
    logs = os.listdir(os.path.join(out, "logs"))
    assert len(logs) == 1 and logs[0].startswith("ride-")
    check = subprocess.run([sys.executable, "-c", "import ev3bike; print(ev3bike.__file__)"],
                           capture_output=True, text=True, env=env, cwd=out, timeout=60)
    assert check.stdout.strip() == os.path.join(out, "ev3bike", "__init__.py")


def _dry(*extra):
    proc = subprocess.run([sys.executable, os.path.join(REPO, "deploy", "deploy.py"), "--dry-run",
                           "--ssh", "/nonexistent/ssh"] + list(extra),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_dry_run_prints_the_commands_and_runs_nothing():
    text = _dry("--host", "robot@bike.local", "--dest", "/home/robot/bike")
    assert "/nonexistent/ssh robot@bike.local 'mkdir -p /home/robot/bike" in text
    assert "tar -C /home/robot/bike -xf - && chmod +x /home/robot/bike/ev3bike-ride.py' < " in text
    assert "/nonexistent/ssh -t robot@bike.local 'dpkg -s python3-yaml" in text
    assert deploy.ARCHIVE_LINE in text and "apt-get install -y python3-yaml" in text
    assert "python3 -m ev3bike --version" in text
    assert "'maker'" in text and "ssh robot@bike.local passwd" in text
    assert "(dry run: nothing was copied)" in text
    assert "ev3bike/physics" not in text and "ev3bike/sim" not in text
    assert "robot@ev3dev.local" in _dry()            # the default host
    assert "python3-yaml" not in _dry("--no-apt").split("check the runtime")[0].split("unpack the bundle")[1]


def _unpack_input(text):
    """The file the printed unpack command reads (``... < PATH``)."""
    (line,) = [l for l in text.splitlines() if "tar -C " in l and "-xf -" in l]
    return shlex.split(line.rsplit(" < ", 1)[1])[0]


def test_a_dry_run_s_unpack_command_reads_a_tar_that_is_still_there_with_bundle_dir(tmp_path):
    # without --bundle-dir the tar is in a temporary directory removed as deploy.py ends: the line says so
    text = _dry()
    assert not os.path.exists(_unpack_input(text))
    assert "# unpack the bundle (that tar file is temporary, removed as deploy.py ends" in text
    # with it, the bundle and DIR.tar are kept: the printed command could be run by hand
    kept = tmp_path / "kept"
    text = _dry("--bundle-dir", str(kept))
    assert _unpack_input(text) == str(kept) + ".tar" and "temporary" not in text
    with tarfile.open(str(kept) + ".tar") as tar:
        names = sorted(m.name for m in tar.getmembers() if m.isfile())
    assert names == _all_files(str(kept)) and deploy.LAUNCHER in names and "gains/default.yaml" in names


def test_a_bundle_dir_whose_tar_exists_is_refused_in_one_line(tmp_path):
    (tmp_path / "kept.tar").write_bytes(b"not mine to overwrite")
    proc = subprocess.run([sys.executable, os.path.join(REPO, "deploy", "deploy.py"), "--dry-run",
                           "--bundle-dir", str(tmp_path / "kept")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.splitlines() == ["deploy: error: --bundle-dir %s: %s.tar exists; give a new folder "
                                        "(the bundle's tar is written afresh beside it)"
                                        % (tmp_path / "kept", tmp_path / "kept")]
    assert not (tmp_path / "kept").exists() and (tmp_path / "kept.tar").read_bytes() == b"not mine to overwrite"


def test_the_apt_sources_edit(tmp_path):
    """The sed of the apt step on a stretch sources.list: dead debian.org lines out, the archive in."""
    sources = tmp_path / "sources.list"
    sources.write_text("deb http://deb.debian.org/debian stretch main contrib non-free\n"
                       "deb http://security.debian.org/debian-security stretch/updates main\n"
                       "deb http://archive.ev3dev.org/debian stretch main\n")
    (what, command), = [s for s in deploy.remote_commands("/x") if "python3-yaml" in s[0]]
    script = command.split("|| { ", 1)[1].rsplit(" && sudo apt-get -o", 1)[0]
    script = script.replace("sudo ", "").replace("/etc/apt/sources.list", str(sources))
    for _ in range(2):                   # twice: the edit is idempotent
        subprocess.run(["bash", "-c", script], check=True)
    lines = sources.read_text().splitlines()
    assert lines == ["# deb http://deb.debian.org/debian stretch main contrib non-free",
                     "# deb http://security.debian.org/debian-security stretch/updates main",
                     "deb http://archive.ev3dev.org/debian stretch main",
                     deploy.ARCHIVE_LINE]
    assert (tmp_path / "sources.list.ev3bike-bak").exists()


FAKE_SSH = """#!/bin/sh
# a local stand-in for ssh: drop the options and the host, run the command here
while [ "${1#-}" != "$1" ]; do shift; done
shift
exec sh -c "$1"
"""


def test_a_deploy_through_a_local_ssh_keeps_logs_and_old_gains(tmp_path):
    ssh = tmp_path / "ssh"
    ssh.write_text(FAKE_SSH)
    ssh.chmod(0o755)
    dest = tmp_path / "brick" / "ev3bike"
    args = [sys.executable, os.path.join(REPO, "deploy", "deploy.py"), "--ssh", str(ssh), "--host", "robot@x",
            "--dest", str(dest), "--no-apt"]
    first = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert first.returncode == 0, first.stdout + first.stderr
    assert "deployed." in first.stdout and "ev3bike 0.1.0" in first.stdout     # the version check ran
    launcher = dest / deploy.LAUNCHER
    assert os.stat(str(launcher)).st_mode & stat.S_IXUSR
    assert (dest / "gains" / "default.yaml").exists() and not (dest / "ev3bike" / "physics").exists()
    (dest / "logs").mkdir()
    (dest / "logs" / "ride-1.csv").write_text("# kept\n")
    (dest / "gains" / "default.yaml").write_text("# my hand edits\n")
    (dest / "ev3bike" / "stale.py").write_text("")
    second = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert second.returncode == 0, second.stdout + second.stderr
    assert (dest / "logs" / "ride-1.csv").read_text() == "# kept\n"
    backups = [n for n in os.listdir(str(dest)) if n.startswith("gains.bak-")]
    assert backups and (dest / backups[0] / "default.yaml").read_text() == "# my hand edits\n"
    assert not (dest / "ev3bike" / "stale.py").exists()
