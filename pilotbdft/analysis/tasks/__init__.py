"""Tasks set the nervous system: the position, force and relax tasks as costs under a stated
disturbance (`disturbance`), evaluated on the linear pilot as H2 norms from Lyapunov
equations (`cost`), minimised over the reflex gains and the co-contraction (`optimize`), and
the verdicts against the experiments' qualitative findings by rules stated beforehand
(`verdicts`).
"""
__all__: list = []
