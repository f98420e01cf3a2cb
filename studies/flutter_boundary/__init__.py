"""Study flutter_boundary (see README.md beside this file)."""
