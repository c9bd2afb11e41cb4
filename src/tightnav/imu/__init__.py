"""imu subpackage."""
