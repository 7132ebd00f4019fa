"""One module per ``sprayplan`` subcommand, each with ``add_parser(subparsers)``."""
