"""helicosim_fmi: the FMI layer shared by the helicosim FMUs (pythonfmu facade helpers)."""
