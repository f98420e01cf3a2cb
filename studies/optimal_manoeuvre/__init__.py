"""Study optimal_manoeuvre (see README.md beside this file)."""
