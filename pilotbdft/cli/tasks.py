"""`pilotbdft tasks`: the position, force and relax tasks' reflex gains and co-contraction
chosen by their costs, their BDFT and admittance, and the verdicts."""
from __future__ import annotations

from pilotbdft.cli._common import UserError, command, progress, wrote


def _options(args):
    from pilotbdft.analysis.tasks.cost import CostOptions
    from pilotbdft.jobs.tasks import TasksOptions
    from pilotbdft.pilot.assembly import ModelOptions
    if not (args.weight > 0):
        raise UserError(f"--weight: must be > 0, got {args.weight:g}")
    from pilotbdft.pilot.params import reflex_latency
    tau = reflex_latency() if args.reflex_delay is None else args.reflex_delay
    if not tau >= 0:
        raise UserError(f"--reflex-delay: must be >= 0 s, got {tau:g}")
    model = ModelOptions(reflex_delay=tau)
    if args.population < 0:
        raise UserError(f"--population: must be >= 0, got {args.population}")
    if args.population and args.gain_groups:
        raise UserError("--population: takes the global gains only, not --gain-groups")
    from pilotbdft.analysis.tasks.optimize import TaskOptions
    search = TaskOptions(gain_groups=args.gain_groups, alpha_grid=_alphas(args.alpha_grid))
    return TasksOptions(model=model, cost=CostOptions(weight=args.weight), search=search,
                        check=not args.no_check, population=args.population, seed=args.seed,
                        population_nominal=args.population_nominal)


def _alphas(text):
    if text is None:
        return ()
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError as exc:
        raise UserError(f"--alpha-grid: comma-separated numbers, got {text!r}") from exc
    if not all(0 < v < float("inf") for v in values) or len(set(values)) != len(values):
        raise UserError(f"--alpha-grid: distinct finite values > 0, got {text!r}")
    return tuple(sorted(values))


def run(args):
    """`pilotbdft tasks`: parse, run the job, print the verdicts."""
    from pilotbdft.jobs.tasks import run_tasks
    options = _options(args)
    doc = run_tasks(args.out, options, progress=progress)
    for task, rec in doc["tasks"].items():
        p = rec["parameters"]
        print(f"{task:8s} kp={p['kp']:.3g} kv={p['kv']:.3g} c={p['c']:.3g}  "
              f"E[stick^2]={rec['stick_angle_variance_rad2']:.3g} rad^2  "
              f"E[F^2]={rec['grip_force_variance_N2']:.3g} N^2")
    for v in doc["verdicts"]:
        print(f"  {v['claim']}: {v['verdict']}")
    dm = doc.get("population", {}).get("design_margin")
    if dm:
        print(f"design gain margin {dm['gain_margin']:.3g} (task {dm['task']}, pilot {dm['pilot']})")
    return wrote(args.out, ["tasks.json", "tasks.nc", "tasks.png"])


def register(sub):
    """Add this command's parser."""
    s = command(sub, "tasks", run, "reflex gains and co-contraction chosen by the position, "
                "force and relax tasks; their BDFT, admittance and verdicts")
    s.add_argument("--weight", type=float, default=1.0,
                   help="effort weight w of every task's cost (dimensionless)")
    s.add_argument("--reflex-delay", type=float, default=None, metavar="S",
                   help="reflex latency [s] (default: the sourced short latency, "
                   "pilot/data/reflex.toml; 0: eq. (57) without delay)")
    s.add_argument("--no-check", action="store_true",
                   help="skip the harmonic-balance check of each optimum")
    s.add_argument("--gain-groups", action="store_true",
                   help="one (kp, kv) per muscle group of pilot/data/muscle_groups.toml "
                   "(linear pilot only: no harmonic-balance check)")
    s.add_argument("--alpha-grid", default=None, metavar="A,B,...",
                   help="alpha values the tasks choose from (default: alpha = 1 fixed)")
    s.add_argument("--population", type=int, default=0, metavar="N",
                   help="sampled pilots: BDFT envelope and PAO margin per task (0: none)")
    s.add_argument("--population-nominal", action="store_true",
                   help="hold each sampled pilot at the nominal pilot's task parameters "
                   "(default: each task re-optimised for each pilot)")
    s.add_argument("--seed", type=int, default=0, help="seed of the sampled pilots")
    s.add_argument("--out", default="results/tasks")
