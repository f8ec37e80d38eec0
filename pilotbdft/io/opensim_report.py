"""The import report of an OpenSim model (`io.opensim`) as short text: what was read, what
was dropped (wrapping surfaces, via points, other muscles, girdle and phantom bodies, other
forces) and what was filled in from the template pilot. The text is printed when a model is
loaded and stored in ``meta.opensim_import.summary`` of the data, so it travels with the
model into every export (pilot-model JSON, scaled TOML, and an MJCF comment)."""
from __future__ import annotations

__all__ = ["import_report", "unchanged_quantities", "with_import_comment"]


def unchanged_quantities(data, template, where="") -> list:
    """Paths of the quantities ({value, unit, source}) that ``data`` has as ``template`` has them.

    Parameters
    ----------
    data, template : dict
        Pilot data documents (the TOML file's structure).
    where : str
        The path prefix (for the recursion).

    Returns
    -------
    list of str
        Dotted paths, muscles and heads by label (``muscles[BIC].heads[BIClong].f0``).

    Examples
    --------
    >>> q = lambda v: {"value": v, "unit": "m", "source": "S1"}
    >>> unchanged_quantities({"stick": {"length": q(0.5), "mass": q(1.0)}},
    ...                      {"stick": {"length": q(0.5), "mass": q(2.0)}})
    ['stick.length']
    """
    if isinstance(data, dict) and "value" in data and "unit" in data:
        return [where] if data == template else []
    if isinstance(data, dict) and isinstance(template, dict):
        return [p for k, v in data.items() if k not in ("meta", "sources") and k in template
                for p in unchanged_quantities(v, template[k], f"{where}.{k}" if where else str(k))]
    if isinstance(data, list) and isinstance(template, list):
        name = lambda v, i: v.get("label", v.get("mobl_name", i)) if isinstance(v, dict) else i
        return [p for i, (v, t) in enumerate(zip(data, template))
                for p in unchanged_quantities(v, t, f"{where}[{name(v, i)}]")]
    return []


def _few(names, n=6) -> str:
    names = list(names)
    return ", ".join(names[:n]) + (", ..." if len(names) > n else "")


def import_report(report: dict) -> str:
    """The short text of an import report (``meta.opensim_import`` of the data): what was
    read, what was dropped, what was filled in from the template pilot.

    Parameters
    ----------
    report : dict
        The report ``opensim_data`` stores in ``data['meta']['opensim_import']``.

    Returns
    -------
    str
        Four lines: the file, then read / dropped / filled in.

    Examples
    --------
    >>> from pathlib import Path
    >>> from pilotbdft.io.opensim import opensim_data
    >>> osim = Path(__file__).parents[2] / "tests/data/opensim/MOBL_ARMS_41.osim"
    >>> text = opensim_data(osim)["meta"]["opensim_import"]["summary"]
    >>> [line.split(":")[0].strip() for line in text.splitlines()[1:]]
    ['read', 'dropped', 'filled in from the template default_pilot.toml']
    """
    kept, d = report["kept"], report["dropped"]
    groups = "; ".join(f"{g} = {' + '.join(b)}" for g, b in kept["bodies"].items())
    labels = list(dict.fromkeys(kept["muscles"].values()))
    read = (f"  read: the masses, COMs and inertias of {groups}; shoulder/elbow/wrist centres, "
            f"gravity, {len(kept['muscles'])} muscle paths into {len(labels)} muscles (f0, l0, "
            "tendon slack, pennation, end points)")
    girdle = d["bodies_frozen_into_airframe_kg"]
    parts = [f"wrapping surfaces of {len(d['wrap_objects'])} muscles "
             f"({sum(map(len, d['wrap_objects'].values()))} wraps)",
             f"{sum(d['via_points'].values())} via points of {len(d['via_points'])} muscles",
             f"{len(d['muscles'])} other muscles ({_few(d['muscles'])})",
             f"{len(girdle)} girdle bodies frozen into the airframe ({_few(girdle)}; "
             f"{sum(girdle.values()):.3g} kg)", f"{len(d['phantom_bodies'])} phantom bodies"]
    if d["inactive_conditional_points"]:
        parts.append(f"conditional points inactive at q = 0 on {len(d['inactive_conditional_points'])} muscles")
    if d["other_forces"]:
        parts.append(f"{len(d['other_forces'])} other forces ({_few(f.split()[-1] for f in d['other_forces'])})")
    parts.append("the Millard2012 curves and activation constants")
    filled = report.get("filled_from_template", {"file": "the template", "quantities": []})
    by_group = {}
    for path in filled["quantities"]:
        head, *rest = path.split(".")
        key = f"joint {rest[-1]}" if head == "joints" and rest else head.split("[")[0]
        by_group.setdefault(key, []).append(path)
    fill = [f"{k} ({len(v)})" for k, v in by_group.items()] + ["alpha joints",
                                                                 "muscle grouping (Table 4)"]
    return "\n".join([f"OpenSim import of {report['file']} (model '{report['model']}', "
                      f"{report['configuration']}):", read, "  dropped: " + "; ".join(parts),
                      f"  filled in from the template {filled['file']}: " + ", ".join(fill)])


def with_import_comment(xml: str, params) -> str:
    """An XML export (MJCF) with the model's import report as a comment after its first
    line, if the model came from OpenSim (else ``xml`` unchanged).

    Parameters
    ----------
    xml : str
        The exported document.
    params : PilotParams
        The model it was exported from.

    Returns
    -------
    str
        The document with the comment.

    Examples
    --------
    >>> from pilotbdft.pilot.params import load_pilot
    >>> with_import_comment("<mujoco/>", load_pilot())
    '<mujoco/>'
    """
    report = ((getattr(params, "data", None) or {}).get("meta") or {}).get("opensim_import")
    if not report or "summary" not in report:
        return xml
    first, nl, rest = xml.partition("\n")
    body = report["summary"].replace("--", "- -")
    if first.startswith("<?xml"):
        return f"{first}\n<!-- {body} -->\n{rest}"
    return f"<!-- {body} -->\n{xml}"
