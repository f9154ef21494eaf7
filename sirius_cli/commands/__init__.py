"""One module per ``sirius`` subcommand: parse options, call one core function, render."""
