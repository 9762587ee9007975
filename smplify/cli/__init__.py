"""Command-line interface: one thin module per command over library calls."""

__all__: list[str] = []
