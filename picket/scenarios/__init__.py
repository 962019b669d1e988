"""Scenario files by kind: the shared header (common), loading any kind (load), one module per kind."""
