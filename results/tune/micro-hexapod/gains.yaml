# PD gains of micro-hexapod from stewart-tune (cmaes, seed 0): a ros2_control
# pid_controller parameter file (ros2_controllers pid_controller, the schema of pid_controller/src/pid_controller.yaml at
# commit d7fa79acc37789c6da240f62c325dfe2891252f2). Units: p in N/m, d in N s/m; state: leg length (m) and rate (m/s); command: effort (N).
# Sign: force = Kp (L_ref - L) + Kd (dL_ref - dL): force in N (positive extends the leg), L the length of leg i (m) from base joint i to platform joint i.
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
        p: 4306973.782194021
        i: 0.0
        d: 5098.979411313821
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg2:
        p: 4299986.17126042
        i: 0.0
        d: 5742.8801081202755
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg3:
        p: 4270952.8298985325
        i: 0.0
        d: 5941.241589761792
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg4:
        p: 4211959.097940036
        i: 0.0
        d: 6742.89294895886
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg5:
        p: 3940707.5798802427
        i: 0.0
        d: 6028.9317394851605
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg6:
        p: 4316910.475293059
        i: 0.0
        d: 5240.37402894661
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
