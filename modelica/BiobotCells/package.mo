within;
package BiobotCells "Cardiomyocyte actuation models of biobot-cosim (Modelica twins of the C FMUs)"
  constant Real pi = 3.141592653589793 "Pi (kept local: no Modelica Standard Library needed)";

  model CalciumTransient "Prescribed Ca2+ transient: cosine rise, exponential decay (paper Eqs 4-5)"
    parameter Real tau_ttp(unit = "s") = 0.080 "Time to peak";
    parameter Real tau_decay(unit = "s") = 0.200 "Exponential decay constant";
    parameter Real T_period(unit = "s") = 1.5 "Beating period";
    parameter Real phase_offset(unit = "s") = 0.0 "Phase offset of this joint";
    parameter Real Ca_diastolic(unit = "uM") = 0.1 "Diastolic Ca2+";
    parameter Real Ca_systolic(unit = "uM") = 1.0 "Systolic Ca2+";
    Real t_local(unit = "s") "Time since the start of this joint's beat";
    Real alpha(unit = "1") "Normalised activation";
    Real Ca(unit = "uM") "Ca2+ concentration";
  equation
    t_local = mod(time - phase_offset, T_period);
    alpha = if t_local <= tau_ttp then 0.5 * (1 - cos(pi * t_local / tau_ttp)) else exp(-(t_local - tau_ttp) / tau_decay);
    Ca = Ca_diastolic + (Ca_systolic - Ca_diastolic) * alpha;
  end CalciumTransient;

  model Land2017 "Land et al. 2017 crossbridge model, rates in 1/s (land2017.md)"
    parameter Real T_ref(unit = "kPa") = 9.2 "Reference tension";
    parameter Real k_TRPN(unit = "1/s") = 100;
    parameter Real n_TRPN(unit = "1") = 2;
    parameter Real Ca50_ref(unit = "uM") = 0.805;
    parameter Real TRPN50(unit = "1") = 0.35;
    parameter Real k_u(unit = "1/s") = 1000;
    parameter Real n_Tm(unit = "1") = 5;
    parameter Real k_uw(unit = "1/s") = 182;
    parameter Real k_ws(unit = "1/s") = 12;
    parameter Real r_w(unit = "1") = 0.5;
    parameter Real r_s(unit = "1") = 0.25;
    parameter Real gamma_s(unit = "1/s") = 8.5;
    parameter Real gamma_w(unit = "1/s") = 615;
    parameter Real phi(unit = "1") = 2.23;
    parameter Real A_eff(unit = "1") = 25;
    parameter Real beta0(unit = "1") = 2.3;
    parameter Real beta1(unit = "uM") = -2.4;
    input Real lambda(unit = "1") "Stretch";
    input Real dlambda_dt(unit = "1/s") "Stretch rate";
    parameter Real Ca_init(unit = "uM") = 0.1 "Ca2+ of the initial steady state";
    // derived constants
    parameter Real k_wu = k_uw * (1 / r_w - 1) - k_ws;
    parameter Real k_su = k_ws * r_w * (1 / r_s - 1);
    parameter Real k_b = k_u * TRPN50 ^ n_Tm / (1 - r_s - (1 - r_s) * r_w);
    parameter Real A = A_eff * r_s / ((1 - r_s) * r_w + r_s);
    parameter Real c_w = phi * k_uw * (1 - r_s) * (1 - r_w) / ((1 - r_s) * r_w);
    parameter Real c_s = phi * k_ws * (1 - r_s) * r_w / r_s;
    parameter Real lambda_init(unit = "1") = 1.0 "Stretch of the initial steady state";
    // closed-form steady state at Ca_init and lambda_init (the diastolic state)
    parameter Real r0 = (Ca_init / (Ca50_ref + beta1 * (min(lambda_init, 1.2) - 1))) ^ n_TRPN;
    parameter Real CaTRPN0 = r0 / (1 + r0);
    parameter Real WU0 = k_uw / (k_wu + k_ws);
    parameter Real SU0 = k_ws * WU0 / k_su;
    parameter Real BU0 = k_b / k_u * min(100, CaTRPN0 ^ (-n_Tm / 2)) / CaTRPN0 ^ (n_Tm / 2);
    parameter Real U0 = 1 / (1 + BU0 + WU0 + SU0);
    input Real Ca(unit = "uM") "Ca2+ concentration";
    Real CaTRPN(start = CaTRPN0, fixed = true);
    Real B(start = BU0 * U0, fixed = true);
    Real W(start = WU0 * U0, fixed = true);
    Real S(start = SU0 * U0, fixed = true);
    Real zeta_w(start = 0, fixed = true);
    Real zeta_s(start = 0, fixed = true);
    Real U;
    Real lambda_m;
    Real Ca50(unit = "uM");
    Real h_lambda;
    Real T_active(unit = "kPa");
  equation
    lambda_m = min(lambda, 1.2);
    Ca50 = Ca50_ref + beta1 * (lambda_m - 1);
    h_lambda = max(0, 1 + beta0 * (lambda_m + min(lambda_m, 0.87) - 1.87));
    U = 1 - B - S - W;
    der(CaTRPN) = k_TRPN * ((Ca / Ca50) ^ n_TRPN * (1 - CaTRPN) - CaTRPN);
    der(B) = k_b * min(100, CaTRPN ^ (-n_Tm / 2)) * U - k_u * CaTRPN ^ (n_Tm / 2) * B;
    der(W) = k_uw * U - (k_wu + k_ws + gamma_w * abs(zeta_w)) * W;
    der(S) = k_ws * W - (k_su + gamma_s * (if zeta_s > 0 then zeta_s elseif zeta_s < -1 then -zeta_s - 1 else 0)) * S;
    der(zeta_w) = A * dlambda_dt - c_w * zeta_w;
    der(zeta_s) = A * dlambda_dt - c_s * zeta_s;
    T_active = h_lambda * (T_ref / r_s) * ((zeta_s + 1) * S + zeta_w * W);
  end Land2017;

  model LandCardiomyocyte "Ca2+ transient + Land 2017 + film torque: the twin of fmus/LandCardiomyocyte"
    parameter Real T_ref(unit = "kPa") = 9.2;
    parameter Real tau_ttp(unit = "s") = 0.080;
    parameter Real tau_decay(unit = "s") = 0.200;
    parameter Real T_period(unit = "s") = 1.5;
    parameter Real phase_offset(unit = "s") = 0.0;
    parameter Real tau_sign(unit = "1") = 1;
    parameter Real A_film(unit = "m2") = 1e-7;
    parameter Real moment_arm(unit = "m") = 5e-4;
    parameter Real gamma_exp(unit = "1") = 1.0;
    parameter Real gain(unit = "1") = 1.0;
    parameter Real lambda0(unit = "1") = 1.0 "Stretch before and at the start of the ramp";
    parameter Real ramp_rate(unit = "1/s") = 0.0 "Stretch rate during the ramp (0: isometric)";
    parameter Real t_ramp_start(unit = "s") = 0.0 "Start of the length ramp";
    parameter Real t_ramp_end(unit = "s") = 0.0 "End of the length ramp";
    Real lambda(unit = "1") "Stretch (length-ramp protocol)";
    Real dlambda_dt(unit = "1/s") "Stretch rate";
    CalciumTransient transient(tau_ttp = tau_ttp, tau_decay = tau_decay, T_period = T_period, phase_offset = phase_offset);
    Land2017 land(T_ref = T_ref, Ca_init = transient.Ca_diastolic, lambda_init = lambda0);
    Real T_active(unit = "kPa") = land.T_active;
    Real Ca(unit = "uM") = transient.Ca;
    Real alpha(unit = "1") = transient.alpha;
    Real tau(unit = "N.m") "Joint torque";
  equation
    dlambda_dt = if time >= t_ramp_start and time < t_ramp_end then ramp_rate else 0;
    lambda = lambda0 + ramp_rate * (min(max(time, t_ramp_start), t_ramp_end) - t_ramp_start);
    land.lambda = lambda;
    land.dlambda_dt = dlambda_dt;
    land.Ca = transient.Ca;
    tau = tau_sign * 1e3 * land.T_active * A_film * moment_arm * transient.alpha ^ gamma_exp * gain;
  end LandCardiomyocyte;
end BiobotCells;
