"""Sub-commands of the ``granular-ms`` command line, one module each.

Each module defines ``register(subparsers)``, which adds its parser and sets ``func`` (a
callable taking the parsed ``argparse.Namespace`` and returning an exit code). Two modules are
helpers, not commands: :mod:`~granular_ms.commands.options` makes the options from the
dataclasses they fill, and :mod:`~granular_ms.commands.types` checks their values.
"""
