"""The staged pipeline (installed as ``acbins.pipeline``): plan -> render -> transform -> label ->
write, driven by Dask distributed, resumable from per-object done-records."""
