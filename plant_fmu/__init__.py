"""The plant FMU facade (a pythonfmu script, built by helicosim.build) and its reference CSVs."""
