"""Study aeroelasticity (see README.md beside this file)."""
