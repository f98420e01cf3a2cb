"""Study control_design (see README.md beside this file)."""
