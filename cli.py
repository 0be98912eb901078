"""Thin shim: ``python cli.py ...`` is the same as ``ftc ...``."""

from ftcanalysis.cli import run

if __name__ == "__main__":
    run()
