"""Study variants (see README.md beside this file)."""
