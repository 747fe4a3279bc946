"""The Zarr store: schema, writer and reader."""
