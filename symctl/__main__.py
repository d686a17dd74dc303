"""`python -m symctl` runs the command line."""

from symctl.cli.app import main

main()
