"""Sub-commands of the ``granular-ms`` command line, one module each.

Each module defines ``register(subparsers)``, which adds its parser and sets ``func`` (a
callable taking the parsed ``argparse.Namespace`` and returning an exit code).
"""
