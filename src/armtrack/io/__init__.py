"""What armtrack reads and writes: the file formats (:mod:`~armtrack.io.formats`), the
provenance of every result file (:mod:`~armtrack.io.provenance`), the places written to, checked
before any work (:mod:`~armtrack.io.outputs`), time series as tables (:mod:`~armtrack.io.tables`),
the progress line of long runs (:mod:`~armtrack.io.progress`) and the one reader of every TOML
file (:mod:`~armtrack.io.toml`)."""
