"""Many files at once: :mod:`.jobs` (the records), :mod:`.plan` (sources to jobs, resume, the lock),
:mod:`.run` (in process, on a pool or on Dask) and :mod:`.progress` (what the user sees)."""
