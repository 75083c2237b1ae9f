"""Start-up on the ev3 path: which modules ``python3 -m ev3bike`` imports, and how long they take.

    python benchmarks/startup.py [--repeat 3] [--json PATH]

Runs, over a still fake sysfs tree (nothing moves; the ride calibrates, runs
0.1 s and stops):

    python -X importtime -m ev3bike --backend ev3 --sysfs-root DIR --once --time-limit 0.1 --log-dir DIR/logs

and reads the ``import time:`` lines (stderr): every module imported, with its
own and cumulative microseconds (one more run with ``python -v`` adds, untimed,
the modules ``importlib.import_module`` loads, which ``-X importtime`` does not
list: the gains file's control law). ev3dev2 is imported inside
``Ev3Hardware.open`` and shows up there too. Groups the modules (ev3bike,
ev3dev2, yaml, standard library, anything else), checks that numpy, scipy,
filterpy and matplotlib are absent, counts the modules once more with
``--telemetry-port`` (listening for a watcher, as the brick does by default on
the real ``/sys``: a tree's ride listens only when asked), and once without ``site``
as the brick starts it: deploy's launcher ``ev3bike-ride.py`` (no ``-m``, so no
``runpy``) beside the package, ``python -S -v`` with the packages' directories on
``PYTHONPATH``. The venv's editable-install finder loads ``pathlib``, ``urllib``,
``importlib.util``, ... before any ride, which a brick's interpreter does not: that count
is the ride's own. It times the interpreter alone (``python -X importtime -c pass``) for comparison. Also measures the two
anchors of the brick estimate (``benchmarks/estimate.py``): the interpreter's
start-up and the import of the ev3dev2 modules the backend uses, in CPU time.
Prints a table and a JSON line.
"""
import argparse
import json
import os
import re
import resource
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _rig  # noqa: E402
from ev3bike.testing.sweep import Sweep  # noqa: E402

LINE = re.compile(r"^import time:\s+(\d+)\s+\|\s+(\d+)\s+\|(\s*)(\S+)\s*$")
FORBIDDEN = ("numpy", "scipy", "filterpy", "matplotlib", "ev3bike.sim", "ev3bike.physics", "ev3bike.sim.backend",
             "ev3bike.lab", "ev3bike.design")
EV3DEV2_IMPORT = "import ev3dev2, ev3dev2.motor, ev3dev2.power, ev3dev2.sensor"


def parse_importtime(stderr):
    modules = []
    for line in stderr.splitlines():
        m = LINE.match(line)
        if m:
            depth = (len(m.group(3)) - 1) // 2
            modules.append((m.group(4), int(m.group(1)), int(m.group(2)), depth))
    return modules


def group(name):
    top = name.split(".")[0]
    if top in ("ev3bike", "ev3dev2", "yaml", "_yaml"):
        return "yaml" if top in ("yaml", "_yaml") else top
    if top in sys.stdlib_module_names or top.startswith("_") and top.lstrip("_") in sys.stdlib_module_names:
        return "stdlib"
    return "other"


def ride_importtime(sweep, repeat):
    """The ride's modules, each with its smallest self/cumulative time over ``repeat`` runs (a loaded machine);
    the rides' tree and logs in ``sweep.directory``, each ride a child process of ``sweep.run``."""
    from ev3bike.testing.sysfs_tree import build_tree

    work = sweep.directory
    gains = _rig.load_gains()
    root = os.path.join(work, "sys")
    build_tree(root, gains.hardware)
    best = None
    # The first run compiles the sources (this machine sets PYTHONDONTWRITEBYTECODE; the brick
    # keeps __pycache__); the others load cached bytecode from a private PYTHONPYCACHEPREFIX.
    cmd, first = _ride_once(sweep, root)
    for _ in range(repeat):
        cmd, modules = _ride_once(sweep, root)
        if best is None:
            best = modules
        else:
            mins = dict((m[0], m) for m in modules)
            best = [(n, min(s, mins.get(n, (n, s))[1]), min(c, mins.get(n, (n, s, c))[2]), d)
                    for n, s, c, d in best]
    # Once more as the brick starts by default: listening for a watcher's request (the ev3 backend on
    # the real /sys listens unless --telemetry-port off; over a --sysfs-root tree it must be asked to).
    _cmd, listening = _ride_once(sweep, root, ["--telemetry-port", str(_free_udp_port())])
    # -X importtime lists what the import statement loads, not importlib.import_module's (the
    # gains file's law module is imported by name): ``python -v`` names every module loaded.
    # (The interpreter's own start loads a few before -X importtime begins: left out, as for ``-c pass``.)
    _cmd, verbose = _ride_once(sweep, root, flag="-v")
    own = subprocess.run([sys.executable, "-v", "-c", "pass"], capture_output=True, text=True).stderr
    timed = set(m[0] for m in best) | set(m.group(1) for m in map(LOADED.match, own.splitlines()) if m)
    untimed = [(name, 0, 0, 0) for name in verbose if name not in timed]
    # As the brick starts it: Brickman runs deploy's launcher (ev3bike-ride.py, no -m: no runpy, whose
    # importlib.util the -m runs above load), on an interpreter with no venv: without site (-S), so that
    # the venv's editable-install finder (pathlib, urllib, importlib.util, contextlib, ...), sitecustomize
    # and _distutils_hack load nothing first and the ride counts every module it brings itself
    _cmd, nosite = _ride_once(sweep, root, flag="-v", site=False)
    bare_nosite = subprocess.run([sys.executable, "-S", "-v", "-c", "pass"], capture_output=True, text=True).stderr
    bare_nosite = [m.group(1) for m in map(LOADED.match, bare_nosite.splitlines()) if m]
    return cmd, best + untimed, first, listening, [m[0] for m in untimed], (nosite, bare_nosite)


def _free_udp_port():
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


#: ``python -v``: a line per module loaded.
LOADED = re.compile(r"^import '([^']+)' #")


def _ride_once(sweep, root, extra=(), flag="importtime", site=True):
    work = sweep.directory
    env = dict(os.environ)
    env.pop("FAKE_SYS", None)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = os.path.join(work, "pycache")
    cmd = [sys.executable] + (["-X", "importtime"] if flag == "importtime" else [flag])
    if site:
        cmd += ["-m", "ev3bike"]
    else:
        cmd += ["-S", _launcher(work)]
        # the packages' directories (ev3dev2, yaml) by hand: no site, no venv
        import ev3dev2
        import yaml
        env["PYTHONPATH"] = os.pathsep.join(sorted(set(os.path.dirname(os.path.dirname(m.__file__))
                                                       for m in (ev3dev2, yaml))))
    cmd += ["--backend", "ev3", "--sysfs-root", root,
            "--once", "--time-limit", "0.1", "--log-dir", os.path.join(work, "logs"), "--gains", _rig.GAINS]
    cmd += list(extra)
    proc = sweep.run(cmd, capture_output=True, universal_newlines=True, cwd=work, env=env)
    if proc.returncode != 0:
        raise SystemExit("ride failed (%d): %s" % (proc.returncode, proc.stderr[-2000:]))
    if flag != "importtime":
        return cmd, [m.group(1) for m in map(LOADED.match, proc.stderr.splitlines()) if m]
    return cmd, parse_importtime(proc.stderr)


def _launcher(work):
    """deploy/deploy.py's launcher, as the brick has it: ``ev3bike-ride.py`` beside the ``ev3bike`` package."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("deploy", os.path.join(_rig.REPO, "deploy", "deploy.py"))
    deploy = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(deploy)
    bundle = os.path.join(work, "bundle")
    if not os.path.isdir(bundle):
        os.makedirs(bundle)
        os.symlink(os.path.join(_rig.REPO, "ev3bike"), os.path.join(bundle, "ev3bike"))
        with open(os.path.join(bundle, deploy.LAUNCHER), "w") as f:
            f.write(deploy.LAUNCHER_TEXT)
    return os.path.join(bundle, deploy.LAUNCHER)


def cpu_time(cmd, repeat):
    """Smallest CPU time (user + sys) of a child process over ``repeat`` runs: steadier than wall time
    on a shared machine."""
    best = None
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run(cmd, check=True, capture_output=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        best = t if best is None or t < best else best
    return best


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs of each measurement; the smallest time counts")
    parser.add_argument("--json", metavar="PATH", help="also write the figures to this file")
    args = parser.parse_args(argv)
    # the rides' tree, logs and bytecode cache go whatever ends the benchmark; a signal ends it (one line)
    with Sweep("ev3bike-startup-", 1, "startup.py") as sweep:
        return measure(args, *ride_importtime(sweep, args.repeat))


def measure(args, cmd, modules, first, listening, untimed, nosite_runs):
    """The figures from the rides' module lists (:func:`ride_importtime`) and the bare interpreter's; printed."""
    nosite, bare_nosite = nosite_runs
    bare = None
    for _ in range(args.repeat):
        run = parse_importtime(subprocess.run([sys.executable, "-X", "importtime", "-c", "pass"],
                                              capture_output=True, text=True).stderr)  # stdlib: cached
        if bare is None or sum(m[1] for m in run) < sum(m[1] for m in bare):
            bare = run
    bare_names = set(m[0] for m in bare)
    groups = {}
    for name, self_us, _cum, _depth in modules:
        g = groups.setdefault(group(name), [0, 0])
        g[0] += 1
        g[1] += self_us
    extra = [m for m in modules if m[0] not in bare_names]
    forbidden = sorted(m[0] for m in modules if any(m[0] == f or m[0].startswith(f + ".") for f in FORBIDDEN))
    others = sorted(m[0] for m in modules if group(m[0]) == "other")
    top_ev3dev2 = [m for m in modules if m[0] in ("ev3dev2.sensor", "ev3dev2.motor")]
    start_s = cpu_time([sys.executable, "-c", "pass"], max(5, args.repeat))
    env_cmd = [sys.executable, "-c", "import os; os.environ['FAKE_SYS'] = '1'; " + EV3DEV2_IMPORT]
    ev3dev2_s = cpu_time(env_cmd, max(5, args.repeat)) - start_s
    figures = {
        "command": " ".join(cmd[:1] + ["-X", "importtime", "-m", "ev3bike"] + cmd[5:]),
        "modules": len(modules), "modules_beyond_bare_interpreter": len(extra),
        "self_us_total": sum(m[1] for m in modules), "self_us_beyond_bare": sum(m[1] for m in extra),
        "bare_interpreter_modules": len(bare), "bare_interpreter_self_us": sum(m[1] for m in bare),
        "groups": {k: {"modules": v[0], "self_us": v[1]} for k, v in groups.items()},
        "forbidden_present": forbidden, "other_modules": others,
        "ev3dev2_cumulative_us": {m[0]: m[2] for m in top_ev3dev2},
        "first_run_self_us_total": sum(m[1] for m in first),
        "first_run_ev3bike_self_us": sum(m[1] for m in first if group(m[0]) == "ev3bike"),
        "slowest_self_us": sorted(((m[1], m[0]) for m in modules), reverse=True)[:10],
        "cpu_python_start_s": start_s, "cpu_ev3dev2_import_s": ev3dev2_s,
        "python": sys.version.split()[0],
        "modules_untimed": untimed,
        "modules_listening_for_telemetry": len(listening) + len(untimed),
        "modules_only_when_listening": sorted(set(m[0] for m in listening) - set(m[0] for m in modules)),
        "modules_without_site": len(nosite), "bare_interpreter_modules_without_site": len(bare_nosite),
        "modules_without_site_beyond_bare": sorted(set(nosite) - set(bare_nosite)),
    }
    print("python -m ev3bike on the ev3 path: %d modules, %.1f ms of import (self times, -X importtime)"
          % (figures["modules"], figures["self_us_total"] / 1000.0))
    print("  (bytecode cached; a first run into an empty cache, compiling every module: %.1f ms, ev3bike's %.1f ms)"
          % (figures["first_run_self_us_total"] / 1000.0, figures["first_run_ev3bike_self_us"] / 1000.0))
    print("  bare interpreter alone: %d modules, %.1f ms; beyond it: %d modules, %.1f ms"
          % (len(bare), figures["bare_interpreter_self_us"] / 1000.0, len(extra),
             figures["self_us_beyond_bare"] / 1000.0))
    for k, v in sorted(groups.items()):
        print("  %-8s %4d modules %8.1f ms" % (k, v[0], v[1] / 1000.0))
    if untimed:
        print("  counted, not timed: %s (imported by importlib.import_module, which -X importtime does not list)"
              % ", ".join(untimed))
    print("  listening for a telemetry watcher, as the brick does by default (--telemetry-port): %d modules "
          "(+ %s)" % (figures["modules_listening_for_telemetry"], ", ".join(figures["modules_only_when_listening"])))
    print("  as the brick starts it (deploy's launcher ev3bike-ride.py, no -m; python -S: no venv, nothing loaded "
          "first): %d modules, %d of them the bare interpreter's (-S -c pass)" % (len(nosite), len(bare_nosite)))
    print("  numpy/scipy/filterpy/matplotlib/PC parts imported: %s" % (", ".join(forbidden) or "none"))
    print("  modules outside stdlib/ev3bike/ev3dev2/yaml: %s" % (", ".join(others) or "none"))
    print("  slowest (self ms): " + ", ".join("%s %.1f" % (n, t / 1000.0) for t, n in figures["slowest_self_us"]))
    print("CPU: python -c pass %.1f ms; + the ev3dev2 modules the backend imports %.1f ms"
          % (start_s * 1000, ev3dev2_s * 1000))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(figures, f, sort_keys=True, indent=1, default=str)
    print(json.dumps(figures, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
