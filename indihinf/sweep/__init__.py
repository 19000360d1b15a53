"""Monte-Carlo flight sweeps over an uncertainty box, on a Dask cluster (``indihinf sweep``).

sampling.py   the samples: a seeded Sobol / Latin-hypercube / random fill of the box, a noise seed per index
stats.py      failure rates with Clopper-Pearson intervals, percentiles
engine.py     chunks flown on Dask (an embedded LocalCluster or a given scheduler), kept as they finish
output.py     sweep.json, samples.csv, JUnit XML and figures
"""
