"""The sweep engine: a sweep file's runs (``spec``), what their filters are told (``describe``),
one run (``run``), the driver over a process pool or a Dask cluster and its results store
(``execute``), and the report (``report``). The command line (``rssbench sweep``,
``sweep-report``) is ``rssbench.sweep_cli``."""
