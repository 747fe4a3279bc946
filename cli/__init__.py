"""The `acbins` command line (typer): thin wrappers over the library and the pipeline."""
