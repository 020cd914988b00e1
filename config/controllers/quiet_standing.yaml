# Arm-free quiet standing: PD plus gravity compensation on six active DOF (paper 003).
# Read by fes_control.controllers.pd_gravity.controller_from_config (load_config()).
quiet_standing_controller:
  ros__parameters:
    # Table I case VI, the one paper 003 section V simulates: both ankle D/P, both knees,
    # right hip abduction/adduction (p4), left hip flexion/extension (q5).
    active_dof: [ankle_left, ankle_right, knee_left, knee_right, hip_abduction_right, hip_left]
    kp_nm_rad: 1000.0     # paper 003 section V: Kp = 1000 I Nm/rad (from [20])
    kv_nm_s_rad: 300.0    # paper 003 section V: Kv = 300 I Nm s/rad
    mass_kg: 66.7         # paper 003 section V subject
    height_m: 1.72
    # The contract's channel map (docs/contracts.md). With it the knees and left hip extension
    # are delivered; ankle and hip-abduction torques have no channel and are reported as
    # unrealised. To deliver the ankles, put triceps_surae_left/right on the spare channels 4
    # and 8 here AND in the stimulator's channel map.
    channel_muscles: [quadriceps_left, hamstrings_left, gluteal_left, none,
                      quadriceps_right, hamstrings_right, gluteal_right, none]
    current_ma: [110.0, 110.0, 110.0, 110.0, 110.0, 110.0, 110.0, 110.0]  # paper 002 III.A
    # Quadriceps, hamstrings and gluteal recruitment curves of this patient profile
    # (config/patients/subject_paper003.yaml).
    patient_profile: subject_paper003
    # Recruitment curves for the muscles the profile does not have, in the plant's muscle model's
    # form (fes_plant_sim.muscles: smoothstep between threshold and saturation pulse width at the
    # reference current, 110 mA unless reference_current_ma is given), no torque-angle factor.
    recruitment:
      # Paper 003 section V: up to 52 Nm of ankle (plantar)flexion torque at 300 us (35 Hz,
      # 20-48 mA, Compex Motion); threshold chosen as for the profile's hamstrings.
      triceps_surae_left: {threshold_pw_us: 80.0, saturation_pw_us: 300.0, max_torque_nm: 52.0}
      triceps_surae_right: {threshold_pw_us: 80.0, saturation_pw_us: 300.0, max_torque_nm: 52.0}
      # Chosen (no source here): dorsiflexors and hip abductors weaker than the plantarflexors.
      tibialis_anterior_left: {threshold_pw_us: 80.0, saturation_pw_us: 300.0, max_torque_nm: 20.0}
      tibialis_anterior_right: {threshold_pw_us: 80.0, saturation_pw_us: 300.0, max_torque_nm: 20.0}
      gluteus_medius_left: {threshold_pw_us: 80.0, saturation_pw_us: 300.0, max_torque_nm: 40.0}
      gluteus_medius_right: {threshold_pw_us: 80.0, saturation_pw_us: 300.0, max_torque_nm: 40.0}
