"""The simulation kernel: one run's SimPy processes (robots, perception, planning, messages,
faults, invariants) and the record a run leaves.
"""
