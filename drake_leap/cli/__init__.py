"""The command line (``drake-leap``): one module per command, the shared options in ``options``."""

from drake_leap.cli.main import main, make_parser

__all__ = ["main", "make_parser"]
