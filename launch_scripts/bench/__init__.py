"""The benchmarks: ``bench`` (the suite), ``bench_comms`` (the comms floor), ``bench_sweep``
(a sweep's rows per minute), ``floor`` (a null-protocol run) and ``soak`` (memory of a long run).
Numbers, not checks (docs/performance.md)."""
