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
        p: 4317313.755717314
        i: 0.0
        d: 5584.454523031545
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg2:
        p: 4315214.299871187
        i: 0.0
        d: 8071.814832234809
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg3:
        p: 4314850.396227844
        i: 0.0
        d: 8143.427587872356
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg4:
        p: 4317632.903170211
        i: 0.0
        d: 6493.932707454286
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg5:
        p: 4317992.8255436765
        i: 0.0
        d: 6162.178968815874
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
      leg6:
        p: 4317650.6233559465
        i: 0.0
        d: 5273.085142341257
        antiwindup: false
        i_clamp_max: 0.0
        i_clamp_min: 0.0
        feedforward_gain: 0.0
        angle_wraparound: false
        save_i_term: true
