"""`python -m acbins.cli` runs the same app as the `acbins` console script."""

from acbins.cli.app import main

main()
