# PD gains of table1 from stewart-tune (cmaes, seed 0): a ros2_control
# pid_controller parameter file (ros2_controllers pid_controller, the schema of pid_controller/src/pid_controller.yaml at
# commit d7fa79acc37789c6da240f62c325dfe2891252f2). Units: p in N/m, d in N s/m; state: leg length (m) and rate (m/s); command: effort (N).
# Sign: force = Kp (L_ref - L) + Kd (dL_ref - dL): force in N (positive extends the leg), L the length of leg i (m) from base joint i to platform joint i.
# Tuned for a controller sampled every 0.001 s: run the controller manager at 1000 Hz.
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
        p: 821134.1946244043
        i: 0.0
        d: 24917.320902304404
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg2:
        p: 998574.0269512868
        i: 0.0
        d: 30285.10094335599
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg3:
        p: 852537.0039124716
        i: 0.0
        d: 25983.85173668115
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg4:
        p: 867633.6134225387
        i: 0.0
        d: 26297.588425576167
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg5:
        p: 493323.85402985074
        i: 0.0
        d: 15195.638504032224
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg6:
        p: 568574.2528058958
        i: 0.0
        d: 17459.607518984958
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
