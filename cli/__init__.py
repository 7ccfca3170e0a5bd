"""The ``aicbba`` command line: a thin Typer layer that parses, delegates and prints."""
