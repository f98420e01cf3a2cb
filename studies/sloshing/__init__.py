"""Study sloshing (see README.md beside this file)."""
