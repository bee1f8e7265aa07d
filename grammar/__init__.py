"""The STL grammar, installed as the data package ``stlgan.grammar`` (see pyproject.toml)."""
