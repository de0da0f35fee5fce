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
# ArduPilot frame layouts (AP_MotorsMatrix setup_quad/hexa/octa_matrix: motor n = index n-1,
# angle from the nose, yaw factor CCW = +1 = CCW here); pifdi-import picks them from
# FRAME_CLASS / FRAME_TYPE.
quad_plus:
  description: "ArduPilot QUAD/PLUS (FRAME_CLASS 1, FRAME_TYPE 0): motor 1 right, 2 left, 3 front, 4 back."
  azimuth_deg: [90.0, -90.0, 0.0, 180.0]
  spin: [CCW, CCW, CW, CW]
quad_cw_x:
  description: "ArduPilot QUAD/CW_X (FRAME_CLASS 1, FRAME_TYPE 14): motors numbered clockwise from front right."
  azimuth_deg: [45.0, 135.0, -135.0, -45.0]
  spin: [CCW, CW, CCW, CW]
hexa_plus_ap:
  description: "ArduPilot HEXA/PLUS (FRAME_CLASS 2, FRAME_TYPE 0): motor 1 on the nose; _ap: ArduPilot's numbering."
  azimuth_deg: [0.0, 180.0, -120.0, 60.0, -60.0, 120.0]
  spin: [CW, CCW, CW, CCW, CCW, CW]
hexa_cw_x:
  description: "ArduPilot HEXA/CW_X (FRAME_CLASS 2, FRAME_TYPE 14): motors numbered clockwise from front right (30 deg)."
  azimuth_deg: [30.0, 90.0, 150.0, -150.0, -90.0, -30.0]
  spin: [CCW, CW, CCW, CW, CCW, CW]
octo_plus:
  description: "ArduPilot OCTA/PLUS (FRAME_CLASS 3, FRAME_TYPE 0): motor 1 on the nose."
  azimuth_deg: [0.0, 180.0, 45.0, 135.0, -45.0, -135.0, -90.0, 90.0]
  spin: [CW, CW, CCW, CCW, CCW, CCW, CW, CW]
quad_h:
  description: "ArduPilot QUAD/H (FRAME_CLASS 1, FRAME_TYPE 3): X positions with the spins reversed (ArduPilot mixes an H frame as an X; a real H frame's arms are not at 45 deg)."
  azimuth_deg: [45.0, -135.0, -45.0, 135.0]
  spin: [CW, CW, CCW, CCW]
quad_plusrev:
  description: "ArduPilot QUAD/PLUSREV (FRAME_CLASS 1, FRAME_TYPE 6): PLUS with the spins reversed."
  azimuth_deg: [90.0, -90.0, 0.0, 180.0]
  spin: [CW, CW, CCW, CCW]
quad_bf_x:
  description: "ArduPilot QUAD/BF_X (FRAME_CLASS 1, FRAME_TYPE 12): Betaflight order, motor 1 rear right."
  azimuth_deg: [135.0, 45.0, -135.0, -45.0]
  spin: [CW, CCW, CCW, CW]
quad_bf_x_rev:
  description: "ArduPilot QUAD/BF_X_REV (FRAME_CLASS 1, FRAME_TYPE 18): Betaflight order, spins reversed."
  azimuth_deg: [135.0, 45.0, -135.0, -45.0]
  spin: [CCW, CW, CW, CCW]
quad_dji_x:
  description: "ArduPilot QUAD/DJI_X (FRAME_CLASS 1, FRAME_TYPE 13): motors numbered anticlockwise from front right."
  azimuth_deg: [45.0, -45.0, -135.0, 135.0]
  spin: [CCW, CW, CCW, CW]
hexa_dji_x:
  description: "ArduPilot HEXA/DJI_X (FRAME_CLASS 2, FRAME_TYPE 13): motors numbered anticlockwise from front right (30 deg)."
  azimuth_deg: [30.0, -30.0, -90.0, -150.0, 150.0, 90.0]
  spin: [CCW, CW, CCW, CW, CCW, CW]
octo_dji_x:
  description: "ArduPilot OCTA/DJI_X (FRAME_CLASS 3, FRAME_TYPE 13): motors numbered anticlockwise from front right (22.5 deg)."
  azimuth_deg: [22.5, -22.5, -67.5, -112.5, -157.5, 157.5, 112.5, 67.5]
  spin: [CCW, CW, CCW, CW, CCW, CW, CCW, CW]
octo_cw_x:
  description: "ArduPilot OCTA/CW_X (FRAME_CLASS 3, FRAME_TYPE 14): motors numbered clockwise from front right (22.5 deg)."
  azimuth_deg: [22.5, 67.5, 112.5, 157.5, -157.5, -112.5, -67.5, -22.5]
  spin: [CCW, CW, CCW, CW, CCW, CW, CCW, CW]
