"""Self-calibration: the routine (``routine.calibrate``), the sweeps in free space (``sweeps``), the
press of nothing and the reference press (``presses``), and the file it writes (``file``).

Import from the modules: this package's own import stays empty, since the factory (``station``)
reads calibration files and the routine builds stations."""
