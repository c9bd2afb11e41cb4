"""ins subpackage."""
