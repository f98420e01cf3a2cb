"""Study coupling (see README.md beside this file)."""
