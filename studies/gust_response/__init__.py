"""Study gust_response (see README.md beside this file)."""
