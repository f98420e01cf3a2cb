"""Study rigid_vs_coupled (see README.md beside this file)."""
