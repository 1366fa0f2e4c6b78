# PD gains of mathworks-stewart from stewart-tune (cmaes, seed 0): a ros2_control
# pid_controller parameter file (ros2_controllers pid_controller, the schema of pid_controller/src/pid_controller.yaml at
# commit d7fa79acc37789c6da240f62c325dfe2891252f2). Units: p in N/m, d in N s/m; state: leg length (m) and rate (m/s); command: effort (N).
# Sign: force = Kp (L_ref - L) + Kd (dL_ref - dL): force in N (positive extends the leg), L the length of leg i (m) from base joint i to platform joint i.
# Tuned for a controller sampled every 0.0012 s: run the controller manager at 833.333 Hz.
pid_controller:
  ros__parameters:
    dof_names:
    - leg1
    - leg2
    - leg3
    - leg4
    - leg5
    - leg6
    command_interface: effort
    reference_and_state_interfaces:
    - position
    - velocity
    use_external_measured_states: false
    enable_feedforward: false
    gains:
      leg1:
        p: 85734.59676506497
        i: 0.0
        d: 11607.636315620633
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg2:
        p: 83684.36323401464
        i: 0.0
        d: 13350.000427264027
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg3:
        p: 87166.04929100975
        i: 0.0
        d: 7341.090801041483
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg4:
        p: 92821.38171285609
        i: 0.0
        d: 15656.905589300985
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg5:
        p: 86643.03689666429
        i: 0.0
        d: 7885.319304391917
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg6:
        p: 88112.38614481463
        i: 0.0
        d: 15357.288460339314
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
