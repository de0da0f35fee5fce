# Motor geometries as data: one entry per preset.
#   azimuth_deg: motor position angle in the body frame, measured from the nose (body +x,
#                FRD), positive towards the right wing (body +y). Motor i sits at
#                r_i = L * [cos(az), sin(az), 0] (FRD, metres).
#   spin:        propeller direction seen from above: CW or CCW. A CCW rotor's reaction
#                torque on the airframe is clockwise seen from above, i.e. +yaw in FRD, so
#                sigma_i = +1 for CCW and -1 for CW in eq. (5) of the paper.
# Index 0 of each list is motor 1.
hexa_x:
  description: "ArduPilot/PX4 Hexa-X numbering (AP_MotorsHexa); motor 1 on the right arm. Matches the paper's text."
  azimuth_deg: [90.0, -90.0, -30.0, 150.0, 30.0, -150.0]
  spin: [CW, CCW, CW, CCW, CCW, CW]
paper_eq5:
  description: "Eq. (5) as written: beta_i = (i-1)*60 deg, motor 1 on the nose, sigma alternating +1/-1."
  azimuth_deg: [0.0, 60.0, 120.0, 180.0, 240.0, 300.0]
  spin: [CCW, CW, CCW, CW, CCW, CW]
quad_x:
  description: "ArduPilot/PX4 Quad-X numbering."
  azimuth_deg: [45.0, -135.0, -45.0, 135.0]
  spin: [CCW, CCW, CW, CW]
octo_x:
  description: "ArduPilot Octa-X numbering."
  azimuth_deg: [22.5, -157.5, 67.5, 157.5, -22.5, -112.5, -67.5, 112.5]
  spin: [CW, CW, CCW, CCW, CCW, CCW, CW, CW]
