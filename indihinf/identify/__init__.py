"""Identification of the control effectiveness G12 and the actuator time constant tau_m from flight logs
(paper Sec. V-A, eqs. 22-24): ``log`` reads and checks a log, ``method`` fits it, ``output`` writes
identified.yaml, ``synthetic`` generates exact logs for tests and benchmarks."""
