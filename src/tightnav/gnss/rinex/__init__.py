"""RINEX observation and navigation file readers."""
