"""Identification of the neuromuscular setting from a measured BDFT: the measured data
(`measured`), the fit of (kp, alpha) (`fit`) on the weighted least-squares problem with
optional nuisance parameters (`problem`), its profile-likelihood intervals (`intervals`),
the model-adequacy tests (`adequacy`), the comparison of activation policies
(`policies`) and the choice of frequencies to measure (`design`).
"""
__all__: list = []
