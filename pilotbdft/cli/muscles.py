"""Table of the muscles at the reference posture."""
from __future__ import annotations



from ._common import load_params, model_opt


def run(args):
    """`pilotbdft muscles`: parse, run the job, report."""
    from ..pilot.assembly import build_pilot_model
    from ..physiology import f3
    from ..pilot.kinematics import moment_arms
    pm = build_pilot_model(load_params(args))
    print(f"{'#':>2} {'name':<11} {'bodies':<19} {'f0 [N]':>7} {'l0 [m]':>7} {'l_ref [m]':>9} "
          f"{'l_norm':>7} {'passive [N]':>11}  moment arms at reference [m] (shoulder, elbow, wrist)")
    for mu in pm.muscles:
        spec = mu["muscle"]
        arms = ", ".join(f"{j} {r:.4f}" for j, r in moment_arms(pm.params, mu["muscle"]).items())
        passive = spec.f0 * float(f3(mu["l_ref"] / mu["l_norm"]))
        print(f"{spec.number:>2} {spec.label:<11} {spec.origin_body + '-' + spec.insertion_body:<19} "
              f"{spec.f0:>7.1f} {spec.l0:>7.4f} {mu['l_ref']:>9.4f} {mu['l_norm']:>7.4f} "
              f"{passive:>11.3f}  {arms}")
    print(f"{len(pm.muscles)} muscles; normalising length: {pm.options['normalisation']} "
          "(x = l / l_norm = 1 at the reference posture)")
    return 0


def register(sub):
    """Add this command's parser."""
    mu = sub.add_parser("muscles", help="table of the muscles at the reference posture")
    model_opt(mu)
    mu.set_defaults(fn=run)
