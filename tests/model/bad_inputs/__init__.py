"""A corpus of awkward and broken photos, generated on demand (nothing binary is committed)."""
