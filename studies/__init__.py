"""Shipped study definitions (``*.toml``), found by name by ``duavnet study NAME``."""
