"""Show the model or export its data."""
from __future__ import annotations

import json

import numpy as np

from pilotbdft.io.files import atomic_text
from pilotbdft.cli._inputs import check_model
from pilotbdft.cli._common import UserError, checked, command, load_params, out_file, model_opt, muscles_opt, muscles_of


def run_show(args):
    """`pilotbdft model show`: bodies, joints, muscles, states, parameters."""
    from pilotbdft.pilot.assembly import build_pilot_model
    params = load_params(args)
    pm = build_pilot_model(params, muscles=muscles_of(args))
    eq = pm.equations()
    print(f"pilot model from {params.path}")
    _print_mechanics(params)
    print(f"muscles: {len(pm.muscles)} ({', '.join(pm.muscle_labels)})")
    print(f"bond graph: {len(pm.model.elements)} elements, {len(pm.model.bonds)} bonds, "
          f"{len(pm.model.signals)} signal links; {eq.nx} states; "
          f"{len(eq.causality.derivative)} inertias in derivative causality "
          f"({', '.join(e.name for e in eq.causality.derivative)}), {eq.implicit.method}")
    if pm.soft_pivot:
        from pilotbdft.analysis.linear.modal import spurious_modes
        f, z = spurious_modes(pm)
        print("singular-perturbation (pivot) modes at the reference posture: " +
              ", ".join(f"{fi:.0f} Hz (zeta {zi:.2f})" for fi, zi in zip(f, z)) +
              " (overdamped ones not listed); BDFT band ends at 8 Hz")
    print("states: " + ", ".join(eq.state_names))
    print("parameters: " + ", ".join(f"{n} [{eq.units.get(n, '')}]" for n in eq.param_names))
    print("sources: " + "; ".join(f"{k}: {v}" for k, v in list(params.sources.items())[:12]))
    return 0


def _print_mechanics(params):
    """Bodies, joints and stick of the data, in SI units."""
    print("bodies:")
    for name, b in params.bodies.items():
        print(f"  {name:<8} mass {b.mass:.4f} kg, COM {np.round(b.com, 4).tolist()} m ({b.frame})")
    print("joints (spherical, 3 rotational DOF each -> 9 DOF):")
    for name, j in params.joints.items():
        tag = " [scaled by alpha]" if name in params.alpha_joints else ""
        print(f"  {name:<8} {j.parent}->{j.child} stiffness {j.stiffness.tolist()} N m/rad, "
              f"damping {j.damping.tolist()} N m s/rad{tag}")
    st = params.stick
    print(f"stick: length {st.length} m, spring {st.spring:.3f} N m/rad, damping "
          f"{st.damping:.3f} N m s/rad, pivot softened by k={st.pivot_stiffness:g} N/m, "
          f"c={st.pivot_damping:g} N s/m")


def run_export(args):
    """`pilotbdft model export`: the model as a pilot-model JSON document (schema 1), or
    the arm + stick as MuJoCo MJCF (`--format mjcf`; muscles as tendons unless --no-muscles)."""
    if args.format != "mjcf" and (args.no_muscles or args.a0 is not None or args.z_up):
        raise UserError("--no-muscles, --a0 and --z-up apply to --format mjcf only")
    if args.format == "mjcf":
        from pilotbdft.io.mjcf import to_mjcf
        out = out_file(args.out, "--out", (".xml", ".mjcf")) if args.out else None
        from pilotbdft.jobs.activations import DEFAULT_A0
        a0 = checked(args.a0 if args.a0 is not None else DEFAULT_A0, "a0")
        from pilotbdft.io.opensim_report import with_import_comment
        params = load_params(args)   # an OpenSim model's import report goes in as a comment
        text = with_import_comment(to_mjcf(params, muscles=not args.no_muscles, a0=a0,
                                           z_up=args.z_up), params)
    else:
        from pilotbdft.io.model_json import export_model
        out = out_file(args.out, "--out", (".json",)) if args.out else None
        text = json.dumps(export_model(load_params(args)), indent=1)
    if out:
        atomic_text(out, text)
        print(f"wrote {out}")
    else:
        print(text)
    return 0


def run_scale(args):
    """`pilotbdft model scale`: a pilot data file for a stature, body mass and sex."""
    from pilotbdft.pilot.scaling import Subject, scale_pilot, write_pilot
    try:
        subject = Subject(args.stature, args.mass, args.sex, args.upper_arm, args.forearm, args.hand)
        sp = scale_pilot(subject, load_params(args), strength_law=args.strength_law)
    except (ValueError, OSError) as exc:  # PilotDataError (unreachable grip) is a ValueError
        raise UserError(f"model scale: {exc}") from None
    try:   # the ranges every --model file is held to: no file that --model would refuse
        check_model(sp.params)
    except UserError as exc:
        detail = str(exc).split(": ", 1)[-1]
        raise UserError(f"model scale --stature {args.stature:g}: {detail}") from None
    path = write_pilot(sp.raw, args.out)
    f = sp.factors
    print(f"wrote {path}: upper arm x{f['upper_arm_length_factor']:.3f}, forearm "
          f"x{f['forearm_length_factor']:.3f}, hand x{f['hand_length_factor']:.3f} in length; "
          f"f0 x{f['strength_law_factor']:.3f} ({args.strength_law}); elbow flexion "
          f"{f['posture_elbow_flexion_deg']:.1f} deg to reach the grip")
    return 0


def register(sub):
    """Add this command's parser and its three actions."""
    msub = sub.add_parser("model", help="show or export the model").add_subparsers(dest="action", required=True)
    command(msub, "show", run_show, "bodies, joints, muscles, states and parameters", model_opt, muscles_opt)
    _export_parser(msub)
    _scale_parser(msub)


def _export_parser(msub):
    me = command(msub, "export", run_export, "the model as versioned JSON (pilot-model schema 1), "
                 "readable by --model; or as MuJoCo MJCF", model_opt, muscles_opt)
    me.add_argument("--format", default="json", choices=["json", "mjcf"],
                    help="json: input data, resolved model and conventions (JSON Schema packaged); "
                    "mjcf: the arm + stick for MuJoCo, muscles as spatial tendons with MuJoCo's "
                    "muscle actuator (its own force law, no reflex; see io/mjcf_muscles.py)")
    me.add_argument("--a0", help="mjcf: the muscles' activation, stored as keyframe 'a0' (default 0.05)")
    me.add_argument("--z-up", action="store_true", help="mjcf: MuJoCo's convention, z up (the "
                    "airframe rotated +90 deg about x, stated in the file's header; default: y up)")
    me.add_argument("--out", metavar="FILE", help="output file (default: standard output)")


def _scale_parser(msub):
    sc = command(msub, "scale", run_scale, "pilot data file scaled to a stature, body mass and sex "
                 "(de Leva 1996 proportions; the cockpit stays fixed)", model_opt)
    sc.add_argument("--stature", type=float, required=True, help="stature [m]")
    sc.add_argument("--mass", type=float, required=True, help="body mass [kg]")
    sc.add_argument("--sex", required=True, help="m or f")
    for seg in ("upper-arm", "forearm", "hand"):
        sc.add_argument(f"--{seg}", type=float, help=f"measured {seg} joint-centre length [m] "
                                                     "(default: proportional to stature)")
    sc.add_argument("--strength-law", default="mass^(2/3)", choices=["mass^(2/3)", "volume"],
                    help="f0 scaling with body size: (m/m0)^(2/3) or muscle volume / fibre length")
    sc.add_argument("--out", required=True, help="TOML file to write")
