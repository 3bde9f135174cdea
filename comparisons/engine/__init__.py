"""Independent tasks run in this process, on a LocalCluster or on a Dask cluster, with a cache of
finished tasks in the output folder (runner.py, cache.py). `bbh validate` and `bbh report` use it."""
