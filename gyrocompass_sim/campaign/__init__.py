"""Campaigns: sweeps and Monte Carlo over the operating envelope (``gyrocompass-sim sweep``).

Imports only the physics core (and dask, pandas, pyarrow when a sweep runs), never ros/ or bag/.
"""
