"""tightnav — tightly coupled GNSS/INS integrated navigation.

Conventions (used everywhere in the package):

- **Groves notation** for frames and quantities: ``r_eb_e`` is the position of the body frame b
  with respect to the Earth frame e, resolved in e; ``v_eb_e`` its velocity; ``C_b_e`` the
  body-to-ECEF direction cosine matrix; ``f_ib_b`` specific force and ``omega_ib_b`` angular rate
  of the body with respect to inertial space, resolved in body axes; ``L_b``, ``lambda_b``,
  ``h_b`` geodetic latitude, longitude and ellipsoidal height. Antenna: ``a``; satellite: ``j``.
- **SI units and radians inside**. Degrees and datasheet units only at I/O, with the unit in the
  name: ``lat_deg``, ``gyro_arw_deg_sqrt_h``, ``pseudorange_sd_m``, ``vx_mps``.
- **Time** is GPS time, as float seconds since the GPS epoch 1980-01-06 (``t_gps_s``) or as
  GPS week + seconds of week. Leap seconds come from a table (:mod:`tightnav.time`).
- **Body frame FRD** (forward, right, down); other mountings are mapped at input.
- **ECEF** is WGS84; the local frames are NED (navigation) and ENU (errors, DOPs).
"""

__version__ = "0.1.0"
