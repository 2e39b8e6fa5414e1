# Rover parameters: the thesis rover (M. Abdo 2006, DH table 2.1, Dynamics.m, Appendix C).
# Another rover is another file with the same keys. Units: SI (m, kg, kg*m^2, m/s^2, rad).
rover:
  name: abdo2006
  gravity: 3.63                 # m/s^2 (Mars); 9.81 for Earth
  dh:                            # one leg's chain, thesis DH table 2.1 (same for all four legs)
    d1: 0.2                      # m, differential link offset along z0 (half the platform width)
    a3: 0.4                      # m, shoulder link length
    a4: 0.05                     # m, wheel radius (wheel centre to contact point)
    alpha: [-1.5707963267948966, 1.5707963267948966, 0.0, 0.0]   # rad, link twists 1..4
    theta3_offset: 3.141592653589793                               # rad, shoulder joint offset
  masses:                        # kg: m0 platform, m1 differential, m2 conjunctional, m3 shoulder, m4 wheel
    m0: 4.0
    m1: 1.0
    m2: 0.0
    m3: 1.0
    m4: 0.5
  platform:
    half_length: 0.30            # m (Dynamics.m "a")
    half_thickness: 0.02         # m (Dynamics.m "b")
  wheel:
    outer_radius: 0.05           # m (= a4)
    inner_radius: 0.03           # m
    density: 98.999999           # kg/m^2 (areal; Dynamics.m)
  # Centres of mass in each link's own DH frame (m); null = computed as in Dynamics.m:
  # rc0 = 0, rc1 = [0, d1/2, 0], rc2 = [0, 0, -d2/2], rc3 = [-a3/2, 0, 0], rc4 = [-a4, 0, 0].
  centres_of_mass: null
  # Inertia tensors about each link's centre of mass, in its DH frame (kg*m^2, 3x3 rows);
  # null = computed as in Dynamics.m / Appendix C.
  inertias: null
  # Joint limits (rad), [lower, upper] per joint in physical labels (frames.JOINTS); null =
  # continuous. Checked every cycle: a sample outside them is refused (UNKNOWN, reason naming the
  # joint, its value and its limits). The defaults keep the contact geometry the model assumes
  # valid for every joint set inside the box: each wheel centre below the hips (the platform's
  # centre plane), its axis within 65 deg of lateral, front contacts ahead of rear ones, left
  # contacts left of right ones (test/test_rest_pose.py checks the box's 256 corners), and a rest
  # pose on random terrain within +-0.1 m and +-15 deg (a seeded sample of the box). At the
  # shortest leg base (shoulders at 9 deg: a side's contacts 0.125 m apart) a 0.2 m step between
  # them admits no rest pose: that is refused with the reason, not guessed. Each range holds the
  # thesis's own (Conf_0..15).
  joint_limits:
    # +-10 deg: the legs of a side turn together (their order is kept); with the shoulders' 65 deg
    # a leg stays within 75 deg of the vertical. At the box's worst corner (differential 10,
    # conjunctional 65, shoulder 65 deg) the wheel centre is still 7 mm below the hips, the wheel
    # then beside the platform (splayed out). The thesis never moves them (0).
    differential_r: [-0.17453292519943295, 0.17453292519943295]
    differential_l: [-0.17453292519943295, 0.17453292519943295]
    # 0 .. +65 deg: the thesis splays the legs outwards up to 60 deg (Conf_6, Conf_7); at 90 deg the
    # wheel would lie flat (axis vertical: no rim point below its centre), at 65 deg its axis is
    # still 25 deg from the vertical. Inwards (negative) the legs pass under the platform and the
    # track narrows by a3 cos(theta3) sin(theta2) per side (to 0.24 m at -10 deg, where a rolled
    # rover's contacts can cross over); the thesis never does it. At 0 the contacts stay d1 = 0.2 m
    # either side of the centre line whatever the shoulders do.
    conjunctional_r: [0.0, 1.1344640137963142]
    conjunctional_l: [0.0, 1.1344640137963142]
    # Shoulders swing outwards (front legs forward, rear legs back; the DH signs are mirrored:
    # +theta3 is forward for RF and LR, backward for RR and LF): 9 .. 65 deg from the vertical.
    # 9 deg: the front and rear wheels of a side (same hip) stay 2 a3 sin 9 = 0.125 m apart, more
    # than a wheel's diameter 2 a4 = 0.1 m (the thesis uses 10 .. 60 deg); 65 deg: see the
    # differential (65 + 10 = 75 deg from the vertical).
    shoulder_rf: [0.15707963267948966, 1.1344640137963142]
    shoulder_rr: [-1.1344640137963142, -0.15707963267948966]
    shoulder_lf: [-1.1344640137963142, -0.15707963267948966]
    shoulder_lr: [0.15707963267948966, 1.1344640137963142]
    # Wheels spin freely (continuous). Their angles still have to be representable: beyond
    # rover_model.MAX_JOINT_ANGLE (1e9 rad) a sine/cosine has lost all precision and is refused.
    wheel_rf: null
    wheel_rr: null
    wheel_lf: null
    wheel_lr: null
