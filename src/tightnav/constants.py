"""Physical and system constants (WGS84, speed of light, GNSS frequencies, Earth rate).

All values in SI units. System-specific values follow the interface control documents
(IS-GPS-200, Galileo OS SIS ICD, BDS-SIS-ICD, GLONASS ICD, IS-QZSS).
"""

from __future__ import annotations

import math

#: Speed of light in vacuum (m/s).
C_MPS = 299_792_458.0

# --- WGS84 ellipsoid -------------------------------------------------------------------------
#: WGS84 semi-major axis / equatorial radius R_0 (m).
WGS84_A_M = 6_378_137.0
#: WGS84 flattening.
WGS84_F = 1.0 / 298.257223563
#: WGS84 semi-minor axis (m).
WGS84_B_M = WGS84_A_M * (1.0 - WGS84_F)
#: WGS84 first eccentricity squared.
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
#: WGS84 first eccentricity (Groves: e = 0.0818191908425).
WGS84_E = math.sqrt(WGS84_E2)
#: WGS84 Earth gravitational constant used by GPS broadcast orbits (m^3/s^2).
WGS84_GM_M3PS2 = 3.986004418e14
#: Earth rotation rate (rad/s), IS-GPS-200 / WGS84.
OMEGA_IE_RADPS = 7.2921151467e-5
#: Earth second gravitational constant J2 (WGS84), used by the ECEF gravity model.
WGS84_J2 = 1.082627e-3

# --- Somigliana normal gravity (seed's normalGravity) --------------------------------------------
#: Normal gravity at the equator (m/s^2).
GAMMA_A_MPS2 = 9.7803267715
#: Normal gravity at the poles (m/s^2).
GAMMA_B_MPS2 = 9.8321863685
#: GM used in the seed's normal-gravity formula (m^3/s^2).
GM_NORMAL_GRAVITY_M3PS2 = 3.986005e14

# --- GNSS system constants -----------------------------------------------------------------------
#: Gravitational constants per system (m^3/s^2).
GM_GPS_M3PS2 = 3.9860050e14
GM_GAL_M3PS2 = 3.986004418e14
GM_BDS_M3PS2 = 3.986004418e14
GM_GLO_M3PS2 = 3.9860044e14
GM_QZS_M3PS2 = 3.986005e14
#: Earth rotation rates per system (rad/s).
OMEGA_E_GPS_RADPS = 7.2921151467e-5
OMEGA_E_GAL_RADPS = 7.2921151467e-5
OMEGA_E_BDS_RADPS = 7.292115e-5
OMEGA_E_GLO_RADPS = 7.292115e-5
OMEGA_E_QZS_RADPS = 7.2921151467e-5
#: GLONASS PZ-90 parameters for the orbit integration.
GLO_A_M = 6_378_136.0
GLO_J2 = 1.0826257e-3

#: Carrier frequencies (Hz).
F_L1_HZ = 1_575_420_000.0  # GPS L1, Galileo E1, QZSS L1, BeiDou B1C
F_L2_HZ = 1_227_600_000.0
F_L5_HZ = 1_176_450_000.0  # GPS L5, Galileo E5a
F_E5B_HZ = 1_207_140_000.0
F_E6_HZ = 1_278_750_000.0
F_B1I_HZ = 1_561_098_000.0
F_B3I_HZ = 1_268_520_000.0
F_G1_BASE_HZ = 1_602_000_000.0
F_G1_STEP_HZ = 562_500.0
F_G2_BASE_HZ = 1_246_000_000.0
F_G2_STEP_HZ = 437_500.0

#: Single-letter RINEX system codes handled by the package.
SYSTEMS = ("G", "R", "E", "C", "J")
SYSTEM_NAMES = {
    "G": "GPS",
    "R": "GLONASS",
    "E": "Galileo",
    "C": "BeiDou",
    "J": "QZSS",
    "I": "IRNSS",
    "S": "SBAS",
}
