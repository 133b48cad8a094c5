"""Beyond one run: Monte Carlo sweeps on Dask (rpoemu sweep)."""
