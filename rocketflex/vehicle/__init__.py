"""The vehicle description: the validated schema, TOML input and output, mass properties over the burn."""
