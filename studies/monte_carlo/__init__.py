"""Study monte_carlo (see README.md beside this file)."""
