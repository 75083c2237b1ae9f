"""``ev3bike model``: the Whipple matrices and the state-space plant of a bike."""
import json

# numpy and the physics are imported by the functions that use them: the ev3bike command registers
# this command at every start (ev3bike watch --help too)


def register(subparsers):
    parser = subparsers.add_parser(
        "model", help="print a bike's Whipple matrices and state-space plant",
        description="Compute the Meijaard (2007) matrices M, C1, K0, K2 of a bike and its state-space plant "
                    "(thesis eq. 2.5) at a forward speed.")
    parser.add_argument("params", metavar="NAME_OR_FILE", help="built-in parameter set (lego, benchmark) or a YAML file")
    parser.add_argument("--speed", type=float, default=None, help="forward speed in m/s (default: the design speed)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", metavar="PNG", default=None,
                        help="also draw the eigenvalues against speed (0-10 m/s, weave and capsize speeds "
                             "marked) into this PNG")
    parser.add_argument("--force", action="store_true",
                        help="replace an existing --plot that is not a PNG image (docs/outputs.md)")
    parser.set_defaults(func=run)


def model_summary(params, speed):
    """The numbers ``ev3bike model --json`` prints, as plain lists."""
    import numpy as np
    from .statespace import check_speed, state_space
    from .whipple import whipple_matrices
    speed = check_speed(speed, "--speed")
    W = whipple_matrices(params)
    ss = state_space(params, speed, W)
    eig = sorted(np.linalg.eigvals(ss.A), key=lambda z: (z.real, z.imag))
    return {
        "params": params.source, "params_sha256": params.sha256, "speed": speed,
        "M": W.M.tolist(), "C1": W.C1.tolist(), "K0": W.K0.tolist(), "K2": W.K2.tolist(),
        "A": ss.A.tolist(), "B": ss.B.tolist(), "G": ss.G.tolist(), "C": ss.C.tolist(),
        "eigenvalues": [[float(z.real), float(z.imag)] for z in eig],
        "motor": params.motor is not None,
        "quantities": {k: float(v) for k, v in W.quantities.items()},
    }


#: the unit of each matrix's entries (Meijaard 2007: V C1 and g K0, V^2 K2 are torques per rad/s and rad)
UNITS = {"M": "kg m^2", "C1": "kg m (times V: N m s/rad)", "K0": "kg m (times g: N m/rad)",
         "K2": "kg (times V^2: N m/rad)"}


def _matrix_lines(name, matrix, unit=""):
    rows = ["  ".join("%12.6g" % v for v in row) for row in matrix]
    pad = " " * (len(name) + 3)
    lines = [("%s = " % name if i == 0 else pad) + row for i, row in enumerate(rows)]
    if unit:
        lines[0] += "   [%s]" % unit
    return lines


def run(args):
    from .params import load_params
    if args.plot:
        from ev3bike.outputs import check_output, is_png
        check_output(args.plot, "--plot", [args.params], force=args.force, replaces=is_png)
    params = load_params(args.params)
    speed = params.design.design_speed if args.speed is None else args.speed
    out = model_summary(params, speed)
    if args.json:
        print(json.dumps(out))
        return 0
    lines = ["%s (%s) at V = %.4g m/s" % (params.name, params.source, speed),
             "Meijaard form  M q'' + V C1 q' + (g K0 + V^2 K2) q = f,  q = [lean, steer]"]
    for key in ("M", "C1", "K0", "K2"):
        lines += _matrix_lines(key, out[key], UNITS[key])
    lines.append("state x = [theta, delta, theta_dot, delta_dot] (rad, rad/s); input: %s"
                 % ("steer duty fraction u (-1..1)" if out["motor"] else "steer torque (N m)"))
    lines += _matrix_lines("A", out["A"], "1/s^2 left of the identity, 1/s right of it")
    lines += _matrix_lines("B", out["B"], "rad/s^2 per unit duty" if out["motor"] else "rad/s^2 per N m")
    eig = ", ".join("%.4g%+.4gj" % tuple(z) if z[1] else "%.4g" % z[0] for z in out["eigenvalues"])
    unstable = sum(1 for z in out["eigenvalues"] if z[0] > 0)
    lines.append("eigenvalues of A (1/s): %s  (%d unstable)" % (eig, unstable))
    from .eigen import self_stable_speeds
    weave, capsize = self_stable_speeds(params)
    lines.append("weave speed %s, capsize speed %s (where the eigenvalues of A(V) cross zero)"
                 % ("%.4g m/s" % weave if weave is not None else "none below 10 m/s",
                    "%.4g m/s" % capsize if capsize is not None else "none below 10 m/s"))
    if weave is not None and capsize is not None and weave < capsize:
        lines.append("self-stable between %.4g and %.4g m/s" % (weave, capsize))
    if args.plot:
        from .eigen import plot_eigenvalues_vs_speed
        plot_eigenvalues_vs_speed(params, args.plot)
        lines.append("plotted %s" % args.plot)
    print("\n".join(lines))
    return 0
