"""pilotbdft: biodynamic feedthrough of a helicopter pilot from a multibond-graph arm model."""

__version__ = "0.1.0"

__all__ = ["__version__"]
