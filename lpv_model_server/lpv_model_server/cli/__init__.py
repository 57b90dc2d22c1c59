"""Command-line tools: thin shells that parse, call the library and report."""
