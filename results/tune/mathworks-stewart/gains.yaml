# PD gains of mathworks-stewart from stewart-tune (cmaes, seed 0): a ros2_control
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
        p: 2563996.7873939564
        i: 0.0
        d: 45485.65369350902
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg2:
        p: 2565462.0021106275
        i: 0.0
        d: 59640.29452926221
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg3:
        p: 2548304.822610575
        i: 0.0
        d: 60284.9937969246
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg4:
        p: 2563512.4940157817
        i: 0.0
        d: 50187.80885492314
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg5:
        p: 2549760.8970833127
        i: 0.0
        d: 39301.47572661035
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg6:
        p: 2565992.4121632627
        i: 0.0
        d: 39724.55079560203
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
