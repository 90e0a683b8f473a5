"""The configuration layer: names and files (CLI options, TOML specs) become library objects.

This is the one place where strings dispatch to rewards, solvers, users and scenarios.
"""
