"""Input/output: self-describing writers (netCDF, CSV) and model interchange.

Lower layers never import this package; it imports them.
"""

from pathlib import Path

__all__ = ["load_model", "MODEL_SUFFIXES"]

MODEL_SUFFIXES = (".toml", ".json", ".osim")


def load_model(path=None, overrides=None):
    """Pilot parameters from a model file chosen by its suffix.

    Parameters
    ----------
    path : path-like, optional
        ``.toml`` (pilot data file), ``.json`` (pilot-model export) or ``.osim``
        (MoBL-ARMS-style OpenSim model); None gives the bundled default pilot.
    overrides : dict, optional
        Values set on top, as in ``pilot.params.load_pilot``.

    Returns
    -------
    PilotParams
        The pilot's data, every number with its unit and source.

    Examples
    --------
    >>> params = load_model()
    >>> len(params.enabled_muscles)
    16
    """
    from pilotbdft.pilot.params import PilotDataError, load_pilot
    if path is None:
        return load_pilot(None, overrides)
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MODEL_SUFFIXES:
        raise PilotDataError(str(path), f"unknown model format {path.suffix or '(no suffix)'!r}; "
                                        f"expected one of {', '.join(MODEL_SUFFIXES)}")
    if not path.is_file():
        raise PilotDataError(str(path), "no such file")
    if suffix == ".json":
        from pilotbdft.io.model_json import load_model_json
        return load_model_json(path, overrides)
    if suffix == ".osim":
        from pilotbdft.io.opensim import load_opensim
        return load_opensim(path, overrides=overrides)
    return load_pilot(path, overrides)
