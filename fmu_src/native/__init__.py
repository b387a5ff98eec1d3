"""C sources built into the FMUs with zig cc (package data for helicosim.build)."""
