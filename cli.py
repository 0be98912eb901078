"""Thin shim: ``python cli.py ...`` is the same as ``ftc ...``."""

import sys

from ftcanalysis.cli import main

if __name__ == "__main__":
    sys.exit(main())
