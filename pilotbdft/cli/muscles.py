"""Table of the muscles at the reference posture."""
from __future__ import annotations

from pilotbdft.cli._common import command, load_params, model_opt

# The chapter's Table 4 as printed: number -> (abbreviation, name, between which bodies)
TABLE4 = {
    1: ("pm", "pectoralis major (stern)", "humerus and shoulder"),
    2: ("pm", "pectoralis major (clav)", "humerus and shoulder"),
    3: ("pm", "pectoralis major (ribs)", "humerus and shoulder"),
    4: ("ldt", "latissimus dorsi (thoracic)", "humerus and shoulder"),
    5: ("ldtl", "latissimus dorsi (lumbar)", "humerus and shoulder"),
    6: ("ldti", "latissimus dorsi (iliac)", "humerus and shoulder"),
    7: ("fcr", "flexor carpi radialis", "humerus and hand"),
    8: ("fcu", "flexor carpi ulnaris", "humerus and hand"),
    9: ("ecr", "extensor carpi radialis", "humerus and hand"),
    10: ("ecu", "extensor carpi ulnaris", "humerus and hand"),
    11: ("bic", "biceps brachii caput l/b", "radius and shoulder"),
    12: ("ticl", "triceps brachii caput longus", "ulna and shoulder"),
    13: ("ticlm", "triceps brachii caput l/m", "humerus and ulna"),
    14: ("bra", "brachialis", "humerus and ulna"),
    15: ("brd", "brachoradialis", "humerus and radius"),
    16: ("prnt", "pronator teres", "humerus and radius"),
}


def _table4(params):
    """The chapter's numbering and names beside the model's labels and MoBL-ARMS heads."""
    print(f"{'#':>2}  {'abbrev':<6} {'name (chapter Table 4)':<30} {'between':<21} "
          f"{'label':<10} MoBL-ARMS heads; anatomical name")
    for m in params.muscles:
        abbrev, name, between = TABLE4.get(m.number, (m.abbrev, "(not in Table 4)", ""))
        state = "" if m.enabled else " [disabled]"
        print(f"{m.number:>2}  {abbrev:<6} {name:<30} {between:<21} {m.label:<10} "
              f"{'+'.join(m.mobl_names)}; {m.name}{state}")
    print()


def run(args):
    """`pilotbdft muscles`: parse, run the job, report."""
    from pilotbdft.pilot.assembly import build_pilot_model
    from pilotbdft.physiology import f3
    from pilotbdft.pilot.kinematics import moment_arms
    params = load_params(args)
    _table4(params)
    pm = build_pilot_model(params)
    print(f"{'#':>2} {'name':<11} {'bodies':<19} {'f0 [N]':>7} {'l0 [m]':>7} {'l_ref [m]':>9} "
          f"{'l_norm':>7} {'passive [N]':>11}  moment arms at reference [m] (shoulder, elbow, wrist)")
    for mu in pm.muscles:
        spec = mu["muscle"]
        arms = ", ".join(f"{j} {r:.4f}" for j, r in moment_arms(pm.params, mu["muscle"]).items())
        passive = spec.f0 * float(f3(mu["l_ref"] / mu["l_norm"]))
        print(f"{spec.number:>2} {spec.label:<11} {spec.origin_body + '-' + spec.insertion_body:<19} "
              f"{spec.f0:>7.1f} {spec.l0:>7.4f} {mu['l_ref']:>9.4f} {mu['l_norm']:>7.4f} "
              f"{passive:>11.3f}  {arms}")
    print(f"{len(pm.muscles)} muscles; normalising length: {pm.options.normalisation} "
          "(x = l / l_norm = 1 at the reference posture)")
    return 0


def register(sub):
    """Add this command's parser."""
    command(sub, "muscles", run, "table of the muscles at the reference posture", model_opt)
