"""Nested seeded splits, merges, and the group-copy file helpers they share."""
