"""``python -m sirius_cli`` runs the command-line interface."""

from sirius_cli.entry import main

main()
