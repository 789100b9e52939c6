"""CLI subcommands: each module here defines ``register(subparsers)`` and is picked up by ``deder``.

One module per top-level command keeps the CLI layer thin and lets features land independently.
"""
