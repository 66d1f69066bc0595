"""What every filter shares: its interface and configuration, its output files, stream checks."""
