"""Show the documented cache, folder by folder, or clear some of it."""
from __future__ import annotations

from pilotbdft.cli._common import UserError, command

__all__ = ["run", "register"]


def _size(n: int) -> str:
    for unit in ("B", "kB", "MB"):
        if n < 1000 or unit == "MB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return ""


def run(args):
    """`pilotbdft cache`: the folders with their sizes, after clearing those asked for."""
    from pilotbdft.jobs.cache import cache_root, run_cache
    names = [n.strip() for n in args.clear.split(",") if n.strip()] if args.clear else []
    if args.clear is not None and not names:
        raise UserError("--clear: name the folders to clear (e.g. steady,operating) or all")
    before = {f.name: f.bytes for f in run_cache()} if names else {}
    try:
        folders = run_cache(names)
    except ValueError as exc:
        raise UserError(f"--clear: {exc}") from exc
    if names:
        freed = sum(before.get(f.name, 0) - f.bytes for f in folders)
        print(f"cleared {', '.join(names)}: {_size(freed)} freed")
    print(f"cache: {cache_root()}")
    for f in folders:
        print(f"  {f.name:<12} {f.files:>6} files {_size(f.bytes):>10}  {f.holds}")
    print(f"  {'total':<12} {sum(f.files for f in folders):>6} files "
          f"{_size(sum(f.bytes for f in folders)):>10}")
    return 0


def register(sub):
    """Add this command's parser."""
    c = command(sub, "cache", run, "show the cache's folders and sizes, or clear some "
                "(every entry is derived again when next needed)")
    c.add_argument("--clear", metavar="FOLDERS",
                   help="comma list of folders to remove (native, code, operating, jacobian, "
                        "steady, activations) or all; not while another pilotbdft runs")
