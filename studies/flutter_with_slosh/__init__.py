"""Study flutter_with_slosh (see README.md beside this file)."""
