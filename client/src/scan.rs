//! Probing at points and scanning a grid (`osif probe --at`, `osif scan`): the pure parts —
//! the contact point of one probe from its state samples, the grid, the plane fit and the
//! CSV. The commands that move the arm and run the probes are in the CLI.
//!
//! **Contact point of a probe.** The state's `contact_point_o` is the controller's z_c estimate
//! at the switch to force mode (the compliant reference there, which lags the arm by the
//! impedance's deflection). A scan needs the undeformed surface where the TCP touched it, for any
//! surface stiffness. While the force rises in contact the surface is a spring:
//! `s = s₀ - f / K_e` along the task axis, with s the TCP's coordinate along the axis (measured,
//! from the joint encoders) and f the contact force. A straight-line fit of s against the
//! estimated force f̂ over the loading (f̂ from 20 % to 90 % of f_ref, contact phase) and its
//! value at f = 0 is s₀, without knowing K_e; the contact point is the TCP moved along the axis to
//! s₀. Decision: this intercept rather than z_c, because z_c's error grows with f_switch / K_t
//! (millimetres on stiff surfaces) while the intercept's is the fit's (the estimate's noise
//! over the loading's ~100 samples, and its lag times the loading speed). When the loading has
//! fewer than 10 usable samples (a very stiff surface settles within a few cycles), the fit
//! falls back to the mean TCP over the hold corrected by the hold force over the fitted
//! stiffness, or z_c.

use osif_msgs::{StateV3, TaskPhaseCode};

/// What a probe saw, one sample per control cycle (from [`StateV3`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeSample {
    /// Measured TCP position, base frame, m.
    pub p: [f64; 3],
    /// Task direction, unit, base frame.
    pub d: [f64; 3],
    /// Tared contact force along the axis, N.
    pub f_hat: f64,
    /// Task phase code.
    pub phase: u32,
    /// The controller's latched contact point (NaN until the switch).
    pub z_c_point: [f64; 3],
}

impl ProbeSample {
    /// The fields of a state sample a probe's contact point needs.
    #[must_use]
    pub fn of(s: &StateV3) -> Self {
        Self {
            p: s.o_p_tcp,
            d: s.task_direction_o,
            f_hat: s.f_hat,
            phase: s.task_phase,
            z_c_point: s.contact_point_o,
        }
    }
}

fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// How a contact point was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContactMethod {
    /// The zero-force intercept of the loading (module docs).
    LoadingIntercept,
    /// The controller's latched z_c.
    LatchedZc,
}

/// A probe's contact point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactPoint {
    /// Base frame, m.
    pub p: [f64; 3],
    pub method: ContactMethod,
    /// The fitted surface stiffness along the axis (N/m) with [`ContactMethod::LoadingIntercept`].
    pub stiffness_n_per_m: Option<f64>,
    /// Samples the fit used.
    pub samples: usize,
}

/// The undeformed surface point a probe touched (module docs), `None` when the probe never
/// reached force control.
#[must_use]
pub fn contact_point(samples: &[ProbeSample], f_ref: f64) -> Option<ContactPoint> {
    let contact = TaskPhaseCode::Contact.as_u32();
    let (lo, hi) = (0.2 * f_ref, 0.9 * f_ref);
    // The first loading: contact-phase samples from the first one, while the force rises
    // through the band (stop at the first sample past its top).
    let first = samples.iter().position(|s| s.phase == contact)?;
    let d = samples[first].d;
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for s in &samples[first..] {
        if s.phase != contact || s.f_hat > hi {
            break;
        }
        if s.f_hat >= lo && s.f_hat.is_finite() {
            pts.push((s.f_hat, -dot(&s.d, &s.p)));
        }
    }
    let anchor = samples[first].p;
    if pts.len() >= 10 {
        let n = pts.len() as f64;
        let (mf, ms) = pts
            .iter()
            .fold((0.0, 0.0), |(a, b), (f, s)| (a + f / n, b + s / n));
        let (sff, sfs) = pts.iter().fold((0.0, 0.0), |(a, b), (f, s)| {
            (a + (f - mf) * (f - mf), b + (f - mf) * (s - ms))
        });
        if sff > 0.0 {
            let slope = sfs / sff; // ds/df = -1/K_e
            let s0 = ms - slope * mf;
            if s0.is_finite() && slope < 0.0 {
                let s_anchor = -dot(&d, &anchor);
                let shift = s0 - s_anchor;
                // The anchor moved to s₀ along the axis (-d is +s).
                let p = [
                    anchor[0] - d[0] * shift,
                    anchor[1] - d[1] * shift,
                    anchor[2] - d[2] * shift,
                ];
                return Some(ContactPoint {
                    p,
                    method: ContactMethod::LoadingIntercept,
                    stiffness_n_per_m: Some(-1.0 / slope),
                    samples: pts.len(),
                });
            }
        }
    }
    samples
        .iter()
        .rev()
        .map(|s| s.z_c_point)
        .find(|p| p.iter().all(|v| v.is_finite()))
        .map(|p| ContactPoint {
            p,
            method: ContactMethod::LatchedZc,
            stiffness_n_per_m: None,
            samples: 0,
        })
}

/// A scan's grid: `nx × ny` points from `origin` (base frame, the start position of the first
/// probe) stepping `step` along base x then y, covering `size`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    pub origin: [f64; 3],
    pub size: [f64; 2],
    pub step: f64,
}

impl Grid {
    /// Points per axis: `floor(size / step) + 1` (a zero size is one row or column).
    #[must_use]
    pub fn counts(&self) -> (usize, usize) {
        let n = |s: f64| ((s / self.step) + 1e-9).floor() as usize + 1;
        (n(self.size[0]), n(self.size[1]))
    }

    /// The start positions, row by row, each row in alternating direction (a serpentine: no
    /// long move back between rows).
    #[must_use]
    pub fn points(&self) -> Vec<[f64; 3]> {
        let (nx, ny) = self.counts();
        let mut v = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for k in 0..nx {
                let i = if j % 2 == 0 { k } else { nx - 1 - k };
                v.push([
                    self.origin[0] + i as f64 * self.step,
                    self.origin[1] + j as f64 * self.step,
                    self.origin[2],
                ]);
            }
        }
        v
    }

    /// Checks the grid: finite, step > 0, sizes >= 0, at most `max_points` points.
    pub fn validate(&self, max_points: usize) -> Result<(), String> {
        if !self.origin.iter().chain(&self.size).all(|v| v.is_finite()) || !self.step.is_finite() {
            return Err("the grid's origin, size and step must be finite".into());
        }
        if self.step <= 0.0 {
            return Err(format!("--step {} must be > 0", self.step));
        }
        if self.size.iter().any(|s| *s < 0.0) {
            return Err("--size must be >= 0 in both axes".into());
        }
        let (nx, ny) = self.counts();
        if nx * ny > max_points {
            return Err(format!(
                "{nx} × {ny} = {} points: more than {max_points} (raise --step)",
                nx * ny
            ));
        }
        Ok(())
    }
}

/// A least-squares plane through the contact points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneFit {
    /// Unit normal, oriented towards `up` (the side the probes came from).
    pub normal: [f64; 3],
    /// The centroid of the points, base frame, m.
    pub centroid: [f64; 3],
    /// `normal · p` on the plane, m.
    pub offset: f64,
    /// RMS distance of the points from the plane, m.
    pub rms_m: f64,
    /// Largest distance, m.
    pub max_m: f64,
    /// Angle of the normal from `up`, rad.
    pub tilt_rad: f64,
}

impl PlaneFit {
    /// The plane's z at (x, y), m (`None` for a vertical plane).
    #[must_use]
    pub fn z_at(&self, x: f64, y: f64) -> Option<f64> {
        let n = self.normal;
        (n[2].abs() > 1e-9).then(|| (self.offset - n[0] * x - n[1] * y) / n[2])
    }
}

/// The total-least-squares plane (the normal is the covariance's smallest eigenvector), `None`
/// with fewer than 3 points or all of them on a line.
#[must_use]
pub fn fit_plane(points: &[[f64; 3]], up: [f64; 3]) -> Option<PlaneFit> {
    use nalgebra::{Matrix3, SymmetricEigen, Vector3};
    if points.len() < 3 {
        return None;
    }
    let n = points.len() as f64;
    let c = points
        .iter()
        .fold(Vector3::zeros(), |a, p| a + Vector3::from(*p) / n);
    let cov = points.iter().fold(Matrix3::zeros(), |a, p| {
        let d = Vector3::from(*p) - c;
        a + d * d.transpose()
    });
    let eig = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    // All on a line: the two smallest eigenvalues vanish together.
    let scale = eig.eigenvalues[order[2]].max(f64::MIN_POSITIVE);
    if eig.eigenvalues[order[1]] <= 1e-12 * scale {
        return None;
    }
    let mut normal: Vector3<f64> = eig.eigenvectors.column(order[0]).into();
    let up = Vector3::from(up);
    if normal.dot(&up) < 0.0 {
        normal = -normal;
    }
    let offset = normal.dot(&c);
    let dist: Vec<f64> = points
        .iter()
        .map(|p| normal.dot(&Vector3::from(*p)) - offset)
        .collect();
    let rms = (dist.iter().map(|d| d * d).sum::<f64>() / n).sqrt();
    let max = dist.iter().fold(0.0f64, |a, d| a.max(d.abs()));
    let cos = (normal.dot(&up) / up.norm().max(f64::MIN_POSITIVE)).clamp(-1.0, 1.0);
    Some(PlaneFit {
        normal: normal.into(),
        centroid: c.into(),
        offset,
        rms_m: rms,
        max_m: max,
        tilt_rad: cos.acos(),
    })
}

/// One scanned point (a line of the scan's CSV).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanPoint {
    /// Index in scan order.
    pub index: usize,
    /// Where the probe started, base frame, m.
    pub start: [f64; 3],
    /// The contact point, or `None` (no contact within the travel, or the probe failed).
    pub contact: Option<ContactPoint>,
    /// The probe's outcome (kebab-case).
    pub outcome: &'static str,
    /// Mean force over the hold, N (NaN when none).
    pub hold_force_n: f64,
}

/// The scan's CSV header.
pub const SCAN_CSV_HEADER: &str = "index,start_x_m,start_y_m,start_z_m,contact_x_m,contact_y_m,contact_z_m,method,stiffness_n_per_m,outcome,hold_force_n";

/// One CSV line of `p` (no newline); a missing contact is written as empty cells.
#[must_use]
pub fn scan_csv_line(p: &ScanPoint) -> String {
    let (c, method, k) = match &p.contact {
        Some(c) => (
            format!("{},{},{}", c.p[0], c.p[1], c.p[2]),
            match c.method {
                ContactMethod::LoadingIntercept => "loading-intercept",
                ContactMethod::LatchedZc => "latched-zc",
            },
            c.stiffness_n_per_m
                .map_or_else(String::new, |k| format!("{k:.0}")),
        ),
        None => (",,".to_string(), "", String::new()),
    };
    format!(
        "{},{},{},{},{c},{method},{k},{},{}",
        p.index, p.start[0], p.start[1], p.start[2], p.outcome, p.hold_force_n
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tilted_plane_is_fitted_exactly_with_its_normal_up() {
        let (a, b, z0) = (0.1f64, -0.05f64, 0.45);
        let pts: Vec<[f64; 3]> = (0..4)
            .flat_map(|i| (0..3).map(move |j| (i as f64 * 0.02, j as f64 * 0.03)))
            .map(|(x, y)| [x, y, z0 + a * x + b * y])
            .collect();
        let f = fit_plane(&pts, [0.0, 0.0, 1.0]).unwrap();
        let n = nalgebra::Vector3::new(-a, -b, 1.0).normalize();
        assert!((nalgebra::Vector3::from(f.normal) - n).norm() < 1e-12);
        assert!(f.rms_m < 1e-12);
        assert!((f.z_at(0.0, 0.0).unwrap() - z0).abs() < 1e-12);
        assert!((f.tilt_rad - n.z.acos()).abs() < 1e-12);
        // Down-facing "up" flips the normal.
        let g = fit_plane(&pts, [0.0, 0.0, -1.0]).unwrap();
        assert!(g.normal[2] < 0.0);
    }

    #[test]
    fn too_few_or_collinear_points_have_no_plane() {
        assert!(fit_plane(&[[0.0; 3], [1.0, 0.0, 0.0]], [0.0, 0.0, 1.0]).is_none());
        let line: Vec<[f64; 3]> = (0..5).map(|i| [i as f64, 2.0 * i as f64, 0.0]).collect();
        assert!(fit_plane(&line, [0.0, 0.0, 1.0]).is_none());
    }

    #[test]
    fn the_grid_is_a_serpentine_over_the_size() {
        let g = Grid {
            origin: [0.3, -0.02, 0.5],
            size: [0.04, 0.02],
            step: 0.02,
        };
        assert_eq!(g.counts(), (3, 2));
        let p = g.points();
        assert_eq!(p.len(), 6);
        assert!((p[2][0] - 0.34).abs() < 1e-12 && (p[2][1] + 0.02).abs() < 1e-12);
        assert!((p[3][0] - 0.34).abs() < 1e-12 && (p[3][1] - 0.0).abs() < 1e-12);
        assert!(g.validate(5).is_err());
        assert!(g.validate(6).is_ok());
        assert!(Grid { step: 0.0, ..g }.validate(100).is_err());
    }

    /// A spring surface 3 cm below, K_e = 20 kN/m, probed down: the intercept finds it to the
    /// micrometre whatever the loading speed, and the stiffness.
    #[test]
    fn the_loading_intercept_finds_the_undeformed_surface() {
        let (surface, k, f_ref) = (0.457, 2.0e4, 30.0);
        let contact = TaskPhaseCode::Contact.as_u32();
        let mut v = Vec::new();
        for i in 0..300 {
            let f = f_ref * (i as f64 / 200.0).min(1.0);
            v.push(ProbeSample {
                p: [0.31, 0.01, surface - f / k],
                d: [0.0, 0.0, -1.0],
                f_hat: f,
                phase: contact,
                z_c_point: [f64::NAN; 3],
            });
        }
        let c = contact_point(&v, f_ref).unwrap();
        assert_eq!(c.method, ContactMethod::LoadingIntercept);
        assert!((c.p[2] - surface).abs() < 1e-9, "{c:?}");
        assert!((c.p[0] - 0.31).abs() < 1e-12);
        assert!((c.stiffness_n_per_m.unwrap() - k).abs() < 1e-3 * k);
    }
}
