"""The GoNet paper's experiments: metrics, the runner and the report (`acbins evaluate`)."""
