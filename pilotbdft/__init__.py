"""pilotbdft: biodynamic feedthrough of a helicopter pilot from a multibond-graph arm model."""
