% PD gains of table1 from stewart-tune (cmaes, seed 0, 1000 episodes).
% Sign convention: force = Kp (L_ref - L) + Kd (dL_ref - dL): force in N (positive extends the leg), L the length of leg i (m) from base joint i to platform joint i.
% Units: SI (m, kg, s, N); Kp in N/m, Kd in N s/m; poses [x y z phi theta psi] (m, rad).
% Generated: edit the tuning, not this file.

Kp = [23471.64223537274 26045.6738163371 24788.312736677475 26128.322562085345 25498.459610567985 26582.660411996505];  % N/m, legs 1..6
Kd = [1625.3561399993455 1793.2244325447443 1989.9561155878887 2089.208153177614 2192.0251827700636 2101.6294017833275];  % N s/m

% the machine (stewart-gym machine file fields)
machine_name = "table1";
base_joints = [0.6427876096865394 -0.766044443118978 0.0; 0.6427876096865394 0.766044443118978 0.0; 0.3420201433256688 0.9396926207859083 0.0; -0.984807753012208 0.17364817766693028 0.0; -0.984807753012208 -0.17364817766693028 0.0; 0.3420201433256688 -0.9396926207859083 0.0];
platform_joints = [0.9993908270190958 -0.03489949670250097 0.0; 0.9993908270190958 0.03489949670250097 0.0; -0.4694715627858909 0.8829475928589269 0.0; -0.5299192642332048 0.8480480961564261 0.0; -0.5299192642332048 -0.8480480961564261 0.0; -0.4694715627858909 -0.8829475928589269 0.0];
lower_mass = [37.17 37.17 37.17 37.17 37.17 37.17];
lower_com = [0.475 0.475 0.475 0.475 0.475 0.475];
lower_inertia = [0.0632 2.8536 2.8536; 0.0632 2.8536 2.8536; 0.0632 2.8536 2.8536; 0.0632 2.8536 2.8536; 0.0632 2.8536 2.8536; 0.0632 2.8536 2.8536];
upper_mass = [37.17 37.17 37.17 37.17 37.17 37.17];
upper_com = [0.475 0.475 0.475 0.475 0.475 0.475];
upper_inertia = [0.0094 1.5921 1.5921; 0.0094 1.5921 1.5921; 0.0094 1.5921 1.5921; 0.0094 1.5921 1.5921; 0.0094 1.5921 1.5921; 0.0094 1.5921 1.5921];
platform_mass = 194.71;
platform_inertia = [48.6775 0.0 0.0; 0.0 48.6775 0.0; 0.0 0.0 97.355];
payload = 0.0;
stroke = [0.95 1.9];
gravity = 9.81;
home = [0.0 0.0 1.0 0.0 0.0 0.0];

% the actuator: tau dF/dt = clip(u, -force_limit, force_limit) - F (force_limit = Inf: none)
force_limit = 4400.0;  % N
time_constant = 0.0064;  % s
% the sensor (white noise, 1 sigma) and the sampled controller (zero-order hold)
length_noise = 1e-06;  % m
rate_noise = 0.0014;  % m/s
sensor_delay = 0.001;  % s
control_period = 0.001;  % s (0: continuous)

% e.g. with Control System Toolbox, leg i's controller: C_i = pid(Kp(i), 0, Kd(i)), sampled: c2d(C_i, control_period)
