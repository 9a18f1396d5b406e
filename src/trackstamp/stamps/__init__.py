"""stamps stage."""
