"""Test-suite configuration: property-based tests are derandomised, so a run is
reproducible and CI cannot pass or fail by the luck of the draw."""
from hypothesis import settings

settings.register_profile("derandomized", derandomize=True, print_blob=True)
settings.load_profile("derandomized")
