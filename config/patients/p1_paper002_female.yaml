# paper 002 II.B candidate 1 (female, 33 y, 55 kg, T9 complete).
# What the paper does not give comes from the tables named below or is chosen as in p3_paper000.yaml (see its comments); max torques scaled from P3 by body mass.
name: p1_paper002_female
source: paper 002 II.B candidate 1 (female, 33 y, 55 kg, T9 complete)
sex: female
height_m: 1.65
mass_kg: 55.0
segments:
  # Drillis and Contini proportions (Winter 2009 Fig. 4.1): paper 002 gives no height; 1.65 m chosen
  ankle_height_m: 0.0643
  shank_m: 0.4059
  thigh_m: 0.4042
  trunk_m: 0.4752
  head_neck_m: 0.3003
  foot_length_m: 0.2508
  upper_arm_m: 0.3069
  forearm_m: 0.2409
  hip_joint_width_m: 0.170   # chosen: about 0.1 H between the hip joint centres (Bell et al. 1990:
                            # 14 % of the inter-ASIS width medial of each ASIS)
environment:
  handle_forward_m: 0.278   # paper 000 Table 1 scaled by height
  handle_height_m: 0.908    # paper 000 Table 1 scaled by height
  seat_height_m: 0.400      # chosen: thigh horizontal when seated (knee height - 7 cm tissue)
  seat_front_m: -0.05       # chosen: seat front edge 5 cm behind the ankle axis
  # The cushion under each thigh (its two contact points share it): force k d (1 + c v_in),
  # Hunt and Crossley's damping that grows with the depth d, so a landing starts at zero force.
  seat_stiffness_n_m: 40000.0   # chosen: a firm cushion, 1-2 cm under the seated body
  seat_damping_s_m: 2.0         # chosen: restitution about 0.3 at 0.5 m/s (3 (1 - e) / 2 v)
  ground_friction: 0.8        # chosen: rubber soles on a clinic floor (0.6-1.0)
stimulation:
  reference_current_ma: 110.0   # paper 002 III.A: current kept constant at 110 mA
muscles:
  # Per group and side. Pulse widths at the reference current (paper 002 II.A: threshold and
  # maximal-contraction pulse widths found by palpation; ON level 320 us for the quadriceps and
  # 250 us for hamstrings and gluteals, paper 002 III.B). max_torque_nm: isometric joint moment
  # at saturation and optimal angle, chosen for a trained paraplegic quadriceps of this size.
  quadriceps_left:  {threshold_pw_us: 90.0, saturation_pw_us: 330.0, max_torque_nm: 58.9}
  quadriceps_right: {threshold_pw_us: 100.0, saturation_pw_us: 340.0, max_torque_nm: 54.6}
  hamstrings_left:  {threshold_pw_us: 80.0, saturation_pw_us: 260.0, max_torque_nm: 24.8}
  hamstrings_right: {threshold_pw_us: 85.0, saturation_pw_us: 270.0, max_torque_nm: 22.3}
  gluteal_left:     {threshold_pw_us: 80.0, saturation_pw_us: 260.0, max_torque_nm: 27.9}
  gluteal_right:    {threshold_pw_us: 80.0, saturation_pw_us: 260.0, max_torque_nm: 26.0}
muscle_dynamics:
  # Shared by every group of this patient unless a muscle entry above overrides a key.
  activation_time_s: 0.10     # chosen: rise of the FES twitch-summed torque
  deactivation_time_s: 0.15   # chosen: relaxation slower than rise
  fatigue_time_s: 40.0        # Riener et al. 1996 fatigue model form; chosen for paraplegic muscle
  recovery_time_s: 300.0      # idem
  min_fitness: 0.25           # idem
  max_velocity_rad_s: 12.0    # chosen: maximal knee extension velocity
  angle_width_rad: 1.0        # chosen: Gaussian width of the torque-angle factor
  frequency_half_hz: 12.0     # chosen: force-frequency half point (fused above ~30 Hz)
  reference_frequency_hz: 25.0  # chosen: frequency at which max_torque_nm is given
passive:
  # Double-exponential elastic moment plus viscous damping (form of Riener and Edrich 1999);
  # angles in the contract's conventions (docs/contracts.md). k_*_nm is the moment at the range
  # end, growing e-fold every 1/slope rad beyond it (knee: every 2.9 deg of hyperextension);
  # values chosen, not identified.
  knee:  {low_rad: -0.05, high_rad: 2.1, k_low_nm: 10.0, k_high_nm: 4.0, slope_per_rad: 20.0,
          damping_nm_s_rad: 3.0}
  hip:   {low_rad: -0.25, high_rad: 2.0, k_low_nm: 10.0, k_high_nm: 4.0, slope_per_rad: 10.0,
          damping_nm_s_rad: 3.0}
  # Ankle: the range ends of Norkin and White (plantarflexion 50 deg, dorsiflexion 20 deg, as
  # in the quiet-standing model), so the relaxed foot rests slightly plantarflexed; its
  # damping is that of a free foot (chosen).
  ankle: {low_rad: -0.87, high_rad: 0.35, k_low_nm: 10.0, k_high_nm: 10.0, slope_per_rad: 10.0,
          damping_nm_s_rad: 1.0}
  neck_stiffness_nm_rad: 60.0   # chosen: voluntary neck control (not paralysed)
  neck_damping_nm_s_rad: 8.0
  # Pelvic obliquity (one hip dropping): passive lumbar lateral bending and hip
  # ab/adductors while the arms hold the trunk upright; chosen (about 3.5 N m/deg).
  obliquity_stiffness_nm_rad: 200.0
  obliquity_damping_nm_s_rad: 10.0
spasticity:
  # Knee flexor spasticity, velocity dependent (Lance 1980 definition), per side. Paper 002 III.A
  # blames it, with the varying hand forces, for the irreproducible sit-down.
  # Chosen: gain = share of that side's hamstrings' max torque at full spasm; velocity
  # threshold (rad/s) of knee motion above which the spasm builds; its time constant (s).
  left:  {gain: 0.30, velocity_threshold_rad_s: 0.8, time_constant_s: 0.15}
  right: {gain: 0.25, velocity_threshold_rad_s: 0.9, time_constant_s: 0.15}
arm_effort:
  # Share of body weight carried through the handles (paper 002 IV: under 50 % after a few
  # trials, about 50 % while sitting down; paper 000: about 10 % in standing, after Bernhardt
  # 2012). It reacts to knee flexion velocity (paper 002 III.A-B) after a voluntary lag.
  share_mean: 0.30
  share_sd: 0.10
  share_max: 0.80
  reaction_gain_s_rad: 0.25     # chosen: extra share per rad/s of knee flexion over comfort
  comfort_velocity_rad_s: 0.9   # chosen: ~50 deg/s
  reaction_time_s: 0.25         # chosen: voluntary reaction lag
  horizontal_stiffness_n_m: 1000.0  # chosen: arms hold the shoulders over the feet
  horizontal_damping_n_s_m: 250.0
  horizontal_max_n: 250.0
  trunk_stiffness_nm_rad: 400.0     # chosen: above the trunk's gravity stiffness m g l
  trunk_damping_nm_s_rad: 80.0
  trunk_max_nm: 150.0
