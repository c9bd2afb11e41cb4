"""GNSS engine: RINEX reading, broadcast ephemeris, corrections, observables and SPP.

Stands alone: nothing here knows about the IMU or the fusion filter.
"""
