//! Physical parameters: the paper's material constants and everything that
//! follows from the Taylor-scale Reynolds number R_lambda (Table I), with the
//! corrections of physics-notes §1–§4.

use serde::{Deserialize, Serialize};

/// Channel width W of the full duct [m] (paper §III).
pub const CHANNEL_W: f64 = 0.2;
/// Channel height H of the full duct [m].
pub const CHANNEL_H: f64 = 0.358;
/// Lagrangian velocity structure constant C0 (Reynolds 2003).
pub const C0: f64 = 7.0;
/// Acceleration constant a0 (Reynolds 2003).
pub const A0: f64 = 3.3;

/// Hydraulic diameter D_H = 2WH/(W+H) [m].
pub fn hydraulic_diameter() -> f64 {
    2.0 * CHANNEL_W * CHANNEL_H / (CHANNEL_W + CHANNEL_H)
}

/// Material and fluid constants of the paper (§III), all in SI units.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Particle radius r [m].
    pub radius: f64,
    /// Particle density rho_i [kg/m^3].
    pub density: f64,
    /// Spring stiffness k [kg/s^2].
    pub stiffness: f64,
    /// Viscous damping gamma0 [kg/s].
    pub damping: f64,
    /// Kinematic viscosity nu [m^2/s].
    pub viscosity: f64,
    /// Fluid density rho_f [kg/m^3]; not stated in the paper, fixed by its
    /// St column (physics-notes §1).
    pub fluid_density: f64,
    /// Drag coefficient C_D (as printed, 0.45).
    pub drag_coefficient: f64,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            radius: 1.0e-5,
            density: 3.0e3,
            stiffness: 1.0,
            damping: 1.0e-6,
            viscosity: 1.64e-5,
            fluid_density: 1.140,
            drag_coefficient: 0.45,
        }
    }
}

impl Material {
    /// Particle mass m = rho_i (4/3) pi r^3 (spheres in 2D too).
    pub fn mass(&self) -> f64 {
        self.density * crate::math::sphere_volume(self.radius)
    }

    /// Binary contact duration t_c = pi / sqrt(2k/m - (gamma0/m)^2) of the
    /// linear spring-dashpot with reduced mass m/2 (physics-notes §4).
    /// `None` when the contact is overdamped.
    pub fn contact_time(&self) -> Option<f64> {
        let m = self.mass();
        let w2 = 2.0 * self.stiffness / m - (self.damping / m).powi(2);
        (w2 > 0.0).then(|| std::f64::consts::PI / libm::sqrt(w2))
    }

    /// Normal restitution e = exp(-(gamma0/m) t_c) of a binary contact.
    pub fn restitution(&self) -> Option<f64> {
        self.contact_time()
            .map(|tc| libm::exp(-self.damping / self.mass() * tc))
    }

    /// Stokes relaxation time tau_i = 4 r^2 rho_i / (18 nu rho_f).
    pub fn stokes_time(&self) -> f64 {
        4.0 * self.radius * self.radius * self.density
            / (18.0 * self.viscosity * self.fluid_density)
    }

    /// Quadratic-drag prefactor beta in 1/tau = beta |u_s - v|,
    /// beta = (3/8) rho_f C_D / (rho_i r) (paper §II.B).
    pub fn quadratic_drag_beta(&self) -> f64 {
        0.375 * self.fluid_density * self.drag_coefficient / (self.density * self.radius)
    }
}

/// Everything that follows from R_lambda for one material (Table I and the
/// turbulence-model time scales at the mean dissipation).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Derived {
    /// Taylor-scale Reynolds number R_lambda.
    pub reynolds: f64,
    /// Mean stream velocity <u_s> = R^2 nu / (15 D_H) [m/s] (eq. Rpipe).
    pub mean_velocity: f64,
    /// Velocity variance sigma_u^2 = <u_s>^2 [m^2/s^2] (L = D_H).
    pub sigma_u2: f64,
    /// Mean dissipation <eps> = sigma_u^3 / D_H [m^2/s^3].
    pub mean_dissipation: f64,
    /// Kolmogorov time tau_eta = sqrt(nu/<eps>) [s].
    pub tau_eta: f64,
    /// Stokes number St = tau_i / tau_eta.
    pub stokes: f64,
    /// Log-dissipation variance sigma_chi^2 = -0.354 + 0.289 ln R.
    pub sigma_chi2: f64,
    /// Lagrangian integral time T_L = 2 sigma_u^2 / (C0 <eps>) [s].
    pub t_lagrangian: f64,
    /// Dissipation time t_eta = C0 nu^(1/2) / (2 a0 <eps>^(1/2)) [s].
    pub t_eta: f64,
    /// chi relaxation time T_chi = 2 sigma_u^2 / (C0 <eps>) [s].
    pub t_chi: f64,
    /// Taylor diffusivity D_E = sigma_u^2 T_L = 2 nu R^2 / (15 C0) [m^2/s].
    pub taylor_diffusivity: f64,
}

impl Derived {
    /// Derives the Reynolds-dependent parameters (physics-notes §1–§2).
    pub fn new(reynolds: f64, m: &Material) -> Self {
        let dh = hydraulic_diameter();
        let nu = m.viscosity;
        let us = reynolds * reynolds * nu / (15.0 * dh);
        let su2 = us * us;
        let eps = su2 * us / dh;
        let tau_eta = libm::sqrt(nu / eps);
        let tl = 2.0 * su2 / (C0 * eps);
        Derived {
            reynolds,
            mean_velocity: us,
            sigma_u2: su2,
            mean_dissipation: eps,
            tau_eta,
            stokes: m.stokes_time() / tau_eta,
            sigma_chi2: -0.354 + 0.289 * libm::log(reynolds),
            t_lagrangian: tl,
            t_eta: C0 * libm::sqrt(nu) / (2.0 * A0 * libm::sqrt(eps)),
            t_chi: tl,
            taylor_diffusivity: su2 * tl,
        }
    }
}

/// The R_lambda of the paper's Table I rows: the sweep a full reproduction
/// needs (the report's missing points are priced against it).
pub const PAPER_R: [f64; 12] = [
    50.0, 100.0, 150.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0, 900.0, 1000.0,
];

/// The paper's Table I as numbers, one row per [`PAPER_R`]: (R, St, <u_s>,
/// <eps>, sigma_u^2), parsed from the one copy of the table,
/// [`PAPER_TABLE_I_TEXT`] (whose text also says how many digits are printed).
pub fn paper_table_i() -> Vec<(f64, f64, f64, f64, f64)> {
    let v = |t: &str| t.parse::<f64>().expect("Table I text is a number");
    PAPER_R
        .iter()
        .zip(PAPER_TABLE_I_TEXT)
        .map(|(&r, t)| (r, v(t[0]), v(t[1]), v(t[2]), v(t[3])))
        .collect()
}

/// Whether a derived value agrees with a printed one to the printed digits:
/// the relative difference is below one unit in the last printed of
/// `sig` significant digits (a half unit plus rounding slack).
pub fn matches_printed(derived: f64, printed: f64, sig: u32) -> bool {
    if printed == 0.0 {
        return derived == 0.0;
    }
    let mag = libm::floor(libm::log10(libm::fabs(printed)));
    let unit = libm::pow(10.0, mag - (sig as f64 - 1.0));
    libm::fabs(derived - printed) <= 0.6 * unit
}

/// Number of significant digits a printed Table I entry carries
/// (counted from its decimal text as printed in the paper).
pub fn printed_digits(text: &str) -> u32 {
    let mantissa = text.split(['e', 'E']).next().unwrap_or(text);
    let digits: String = mantissa.chars().filter(|c| c.is_ascii_digit()).collect();
    let trimmed = digits.trim_start_matches('0');
    trimmed.len().max(1) as u32
}

/// The paper's Table I as printed (St, <u_s>, <eps>, sigma_u^2 for each R
/// of [`PAPER_R`]): the one copy of the table, kept as text because the
/// printed digits say how closely a derived value must match.
pub const PAPER_TABLE_I_TEXT: [[&str; 4]; 12] = [
    ["0.0019", "0.01065", "4.708e-6", "0.0001134"],
    ["0.0153", "0.04260", "3.013e-4", "0.001815"],
    ["0.0516", "0.09586", "3.432e-3", "0.009189"],
    ["0.1223", "0.1704", "1.928e-2", "0.02904"],
    ["0.4127", "0.3834", "2.197e-1", "0.1470"],
    ["0.9781", "6.817", "1.234e0", "0.4647"],
    ["1.9105", "1.065", "4.708e0", "1.134"],
    ["3.3016", "1.534", "1.406e1", "2.352"],
    ["5.2426", "2.088", "3.545e1", "4.358"],
    ["7.8257", "2.727", "7.899e1", "7.434"],
    ["11.1412", "3.451", "1.601e2", "1.191"],
    ["15.2840", "4.260", "3.013e2", "18.15"],
];

/// The columns where the paper's printed Table I differs from a derived row
/// beyond the digits it prints: (column, printed value), empty if R is not
/// one of its rows. Part of the library, not of `chanmix params`, because
/// the physics tests hold the printed table against the formulas too.
pub fn paper_differences(d: &Derived) -> Vec<(String, f64)> {
    let mut out = Vec::new();
    for (k, row) in paper_table_i().iter().enumerate() {
        if row.0 == d.reynolds {
            let cols = [
                ("St", d.stokes, row.1),
                ("u_s", d.mean_velocity, row.2),
                ("eps", d.mean_dissipation, row.3),
                ("sigma_u2", d.sigma_u2, row.4),
            ];
            for (c, (name, ours, printed)) in cols.iter().enumerate() {
                if !matches_printed(*ours, *printed, printed_digits(PAPER_TABLE_I_TEXT[k][c])) {
                    out.push((name.to_string(), *printed));
                }
            }
        }
    }
    out
}
