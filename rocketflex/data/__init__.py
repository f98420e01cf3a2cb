"""The built-in vehicles (TOML files, loaded by name: `default`, `uniform-beam`, ...)."""
