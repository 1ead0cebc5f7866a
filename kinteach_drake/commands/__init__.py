"""Subcommands of the ``kinteach`` CLI (see kinteach_drake.cli)."""
