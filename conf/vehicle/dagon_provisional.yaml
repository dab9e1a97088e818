# Provisional Dagon-like hovering AUV: physically plausible round numbers, sized so that
# commands of +-13 give the speeds (|u| < 0.5 m/s, |r| ~ 1 rad/s) and time constants
# (about 3 s in surge and yaw) seen in the Dagon logs.
# conf/vehicle/dagon.yaml (identified from the real logs by auvjax.identify) replaces it
# as the nominal context.
name: dagon_provisional
gravity: 9.81
rigid_body:
  mass: 75.0                       # kg
  inertia: [4.0, 6.0, 8.0]         # kg m^2 about the body origin
  r_g: [0.0, 0.0, 0.0]             # m
buoyancy:
  force: 735.75                    # N, neutrally buoyant
  r_b: [0.0, 0.0, -0.03]           # m, 3 cm above the CG: passive roll/pitch stability
added_mass: [20.0, 50.0, 60.0, 1.0, 3.0, 4.0]      # kg, kg m^2
damping:
  linear: [8.0, 5.0, 30.0, 2.0, 2.0, 1.0]          # N s/m, N m s/rad
  quadratic: [40.0, 30.0, 100.0, 2.0, 2.0, 3.0]    # N s^2/m^2, N m s^2/rad^2
thrusters:
  - {name: th1, position: [0.0, -0.2, 0.0], direction: [1.0, 0.0, 0.0], k_quad: 0.05, k_lin: 0.0, command_limit: 13.0}
  - {name: th2, position: [0.0,  0.2, 0.0], direction: [1.0, 0.0, 0.0], k_quad: 0.05, k_lin: 0.0, command_limit: 13.0}
  - {name: th3, position: [-0.5, 0.0, 0.0], direction: [0.0, 1.0, 0.0], k_quad: 0.05, k_lin: 0.0, command_limit: 13.0}
