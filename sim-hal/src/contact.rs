//! Contact at the TCP: a plane (`surface`) and a gear-on-shaft assembly (`shaft`).
//!
//! ## Normal force: Hunt–Crossley, velocity-normalised (Lankarani–Nikravesh form)
//! `f_n = K δ (1 + χ δ̇ / v₀)`, clamped at `f_n >= 0`, with δ the penetration, δ̇ its rate and v₀
//! the penetration rate latched at the onset of the contact (floored at [`V0_FLOOR`]).
//! Why this and not a linear spring-damper: written in `x = δ ω / v₀`, `s = ω t`
//! (`ω² = K / m`) the impact of a mass on it is `x'' = -x (1 + χ x')`, which contains neither the
//! mass, nor K, nor the impact speed. So one χ, found once at setup from the configured
//! coefficient of restitution λ ([`chi_for_restitution`]), reproduces λ for *any* effective mass
//! of the arm at the TCP (which depends on the pose) and any impact speed; a linear damper
//! `c = 2 ζ sqrt(K m)` would need m. It also has no damping force at rest (a static contact is
//! exactly `K δ`), and the force is continuous at touch-down and never pulls (no stickiness).
//!
//! ## Tangential force: regularised Coulomb
//! `f_t = -μ f_n v_t / sqrt(|v_t|² + v_ε²)` with `v_ε =` [`FRICTION_V_EPS`]: Coulomb above a few
//! mm/s, viscous below (it cannot hold a static tangential load: it creeps at `v ~ v_ε f_t / (μ f_n)`).
//! v_ε trades that creep against the stiffness of the friction law for the explicit physics step
//! (slope `μ f_n / v_ε` must keep `slope dt / m_eff` well under 2).
//!
//! ## Contact point
//! Forces act at the TCP, with no contact moment. For the shaft the force is computed from the
//! geometry of the hole's rim but applied at the TCP.

use nalgebra::{Vector2, Vector3};

/// Impacts slower than this are damped as if they were this fast, m/s: keeps the damping
/// coefficient `χ K δ / v₀` bounded for a resting contact reached at crawling speed.
pub const V0_FLOOR: f64 = 0.01;
/// Regularisation speed of the Coulomb friction law, m/s.
pub const FRICTION_V_EPS: f64 = 2e-3;

/// The contact material: stiffness K_e (N/m), Hunt–Crossley χ (from λ), friction μ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactMaterial {
    /// K_e, N/m.
    pub stiffness: f64,
    /// Configured coefficient of restitution λ.
    pub restitution: f64,
    /// Hunt–Crossley damping factor χ that reproduces λ.
    pub chi: f64,
    /// Coulomb coefficient μ.
    pub friction: f64,
}

impl ContactMaterial {
    /// A material with stiffness `k`, restitution `lambda` in (0, 1], friction `mu`.
    pub fn new(k: f64, lambda: f64, mu: f64) -> Self {
        Self {
            stiffness: k,
            restitution: lambda,
            chi: chi_for_restitution(lambda),
            friction: mu,
        }
    }
}

/// Exit speed / impact speed of `x'' = -max(x (1 + χ x'), 0)` from `x = 0, x' = 1` (RK4).
fn restitution_of_chi(chi: f64) -> f64 {
    let acc = |x: f64, v: f64| -(x * (1.0 + chi * v)).max(0.0);
    let h = 1e-3;
    let (mut x, mut v) = (0.0_f64, 1.0_f64);
    // The contact lasts about π in these units (less with damping); 20 is far beyond it.
    for _ in 0..20_000 {
        let (k1x, k1v) = (v, acc(x, v));
        let (k2x, k2v) = (v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v));
        let (k3x, k3v) = (v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v));
        let (k4x, k4v) = (v + h * k3v, acc(x + h * k3x, v + h * k3v));
        let xn = x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        let vn = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        if xn <= 0.0 && vn < 0.0 {
            // Linear interpolation of the velocity at the crossing.
            let s = x / (x - xn);
            return -(v + s * (vn - v));
        }
        if vn >= 0.0 || xn > 0.0 {
            x = xn;
            v = vn;
        }
    }
    // Never left (χ so large that it stuck at zero speed): no rebound.
    0.0
}

/// The Hunt–Crossley χ whose point-mass impact has restitution `lambda` (bisection on the
/// monotone `e(χ)`; setup only). `lambda >= 1` gives 0.
pub fn chi_for_restitution(lambda: f64) -> f64 {
    // NaN too gives no damping (the scenario validates λ before this).
    if lambda >= 1.0 || lambda.is_nan() {
        return 0.0;
    }
    let lambda = lambda.max(1e-3);
    let mut hi = 1.0;
    while restitution_of_chi(hi) > lambda && hi < 1e6 {
        hi *= 2.0;
    }
    let mut lo = 0.0;
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if restitution_of_chi(mid) > lambda {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// A plane `n · p = height` (n unit); the solid is below it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Surface {
    /// Unit normal, pointing out of the solid.
    pub normal: Vector3<f64>,
    /// Height of the plane along the normal, m.
    pub height: f64,
    /// Material.
    pub material: ContactMaterial,
}

/// A shaft with a chamfered top edge and a bottom stop, and the gear carried at the TCP.
///
/// Geometry (all in the base frame, shaft axis vertical): the gear's hole axis is at the TCP's
/// x, y plus the gripper's misalignment; the gear's bottom face is at the TCP height. With `ρ` the
/// distance between hole axis and shaft axis, the rim of the hole overhangs the shaft's surface by
/// `u = ρ - clearance` on the near side. In the (u, z) half plane the shaft is solid for `z <= top`
/// and `u > 0` below the chamfer, `u > z - (top - chamfer)` on the 45° chamfer, and the whole top
/// face above it; the rim point (u, z_tcp) is pushed out along the nearest of the three boundary
/// lines (wall, chamfer, top face). The shaft's radius is not needed: it is taken larger than any
/// offset. Independently, the bottom stop pushes up when the gear is `depth` below the top.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shaft {
    /// Shaft axis x, y, m.
    pub axis: Vector2<f64>,
    /// Height of the shaft's top face, m.
    pub top: f64,
    /// Radial clearance between hole and shaft, m.
    pub clearance: f64,
    /// Size of the 45° chamfer on the shaft's top edge, m.
    pub chamfer: f64,
    /// Insertion depth to the bottom stop, m.
    pub depth: f64,
    /// Hole axis minus TCP, x, y, m (the part sits off-centre in the gripper).
    pub misalignment: Vector2<f64>,
    /// Material of shaft and stop.
    pub material: ContactMaterial,
}

/// The environment the TCP can touch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EnvironmentKind {
    /// Free space.
    None,
    /// A plane.
    Surface(Surface),
    /// Gear on shaft.
    Shaft(Shaft),
}

/// What one contact evaluation found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactSample {
    /// Force of the environment on the robot at the TCP, base frame, N.
    pub force: Vector3<f64>,
    /// Largest penetration over the active contacts, m (0 when apart).
    pub penetration: f64,
    /// Any contact active.
    pub in_contact: bool,
}

impl ContactSample {
    /// No contact.
    pub const FREE: Self = Self {
        force: Vector3::new(0.0, 0.0, 0.0),
        penetration: 0.0,
        in_contact: false,
    };
}

/// Onset latch of one contact channel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Latch {
    active: bool,
    v0: f64,
}

impl Latch {
    fn v0(&self, rate: f64) -> f64 {
        if self.active {
            self.v0
        } else {
            rate.max(V0_FLOOR)
        }
    }
}

/// One contact channel's geometry at a state: penetration, outward normal.
#[derive(Debug, Clone, Copy)]
struct Geometry {
    depth: f64,
    normal: Vector3<f64>,
}

/// An environment with its contact latches. RT-safe after construction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Environment {
    kind: EnvironmentKind,
    latch: [Latch; 2],
}

fn material_force(
    m: &ContactMaterial,
    latch: &Latch,
    g: &Geometry,
    v: &Vector3<f64>,
) -> Vector3<f64> {
    let rate = -g.normal.dot(v);
    let v0 = latch.v0(rate);
    let fn_ = (m.stiffness * g.depth * (1.0 + m.chi * rate / v0)).max(0.0);
    let vt = v + g.normal * rate;
    let ft = if m.friction > 0.0 {
        -vt * (m.friction * fn_ / (vt.norm_squared() + FRICTION_V_EPS * FRICTION_V_EPS).sqrt())
    } else {
        Vector3::zeros()
    };
    g.normal * fn_ + ft
}

impl Environment {
    /// An environment, no contact yet.
    pub fn new(kind: EnvironmentKind) -> Self {
        Self {
            kind,
            latch: [Latch::default(); 2],
        }
    }

    /// What it is.
    pub fn kind(&self) -> &EnvironmentKind {
        &self.kind
    }

    /// The material of the environment, if any.
    pub fn material(&self) -> Option<&ContactMaterial> {
        match &self.kind {
            EnvironmentKind::None => None,
            EnvironmentKind::Surface(s) => Some(&s.material),
            EnvironmentKind::Shaft(s) => Some(&s.material),
        }
    }

    /// Is any contact latched (was active after the last [`Environment::commit`])?
    pub fn latched(&self) -> bool {
        self.latch.iter().any(|l| l.active)
    }

    /// A lower bound on the distance the TCP must travel before any contact can start, m
    /// (infinite in free space; 0 when it may already be touching). RT-safe.
    pub fn distance_bound(&self, p: &Vector3<f64>) -> f64 {
        match &self.kind {
            EnvironmentKind::None => f64::INFINITY,
            EnvironmentKind::Surface(s) => (s.normal.dot(p) - s.height).max(0.0),
            EnvironmentKind::Shaft(s) => (p.z - s.top).max(0.0),
        }
    }

    fn geometries(&self, p: &Vector3<f64>) -> [Option<Geometry>; 2] {
        match &self.kind {
            EnvironmentKind::None => [None, None],
            EnvironmentKind::Surface(s) => {
                let depth = s.height - s.normal.dot(p);
                [
                    (depth > 0.0).then_some(Geometry {
                        depth,
                        normal: s.normal,
                    }),
                    None,
                ]
            }
            EnvironmentKind::Shaft(s) => {
                let z = p.z;
                let c = Vector2::new(p.x, p.y) + s.misalignment - s.axis;
                let rho = c.norm();
                let u = rho - s.clearance;
                let chat = if rho > 1e-12 {
                    Vector3::new(c.x / rho, c.y / rho, 0.0)
                } else {
                    Vector3::zeros()
                };
                let z_chamfer = s.top - s.chamfer;
                // Inside the solid: below the top and beyond the wall or chamfer line.
                let inside = z < s.top && u > 0.0 && u > z - z_chamfer;
                let main = if inside {
                    let wall = u;
                    let chamfer = (u - (z - z_chamfer)) * std::f64::consts::FRAC_1_SQRT_2;
                    let topface = s.top - z;
                    let g = if wall <= chamfer && wall <= topface {
                        Geometry {
                            depth: wall,
                            normal: -chat,
                        }
                    } else if chamfer <= topface && s.chamfer > 0.0 {
                        Geometry {
                            depth: chamfer,
                            normal: (Vector3::z() - chat) * std::f64::consts::FRAC_1_SQRT_2,
                        }
                    } else {
                        Geometry {
                            depth: topface,
                            normal: Vector3::z(),
                        }
                    };
                    Some(g)
                } else {
                    None
                };
                let stop = (s.top - s.depth) - z;
                [
                    main,
                    (stop > 0.0).then_some(Geometry {
                        depth: stop,
                        normal: Vector3::z(),
                    }),
                ]
            }
        }
    }

    /// The contact force at TCP position `p` and velocity `v` (base frame), without changing
    /// the latches (so integrator stages can call it). RT-safe.
    pub fn evaluate(&self, p: &Vector3<f64>, v: &Vector3<f64>) -> ContactSample {
        let Some(m) = self.material() else {
            return ContactSample::FREE;
        };
        let mut out = ContactSample::FREE;
        for (g, latch) in self.geometries(p).iter().zip(&self.latch) {
            if let Some(g) = g {
                out.force += material_force(m, latch, g, v);
                out.penetration = out.penetration.max(g.depth);
                out.in_contact = true;
            }
        }
        out
    }

    /// Updates the onset latches after a physics step ended at `p`, `v`. RT-safe.
    pub fn commit(&mut self, p: &Vector3<f64>, v: &Vector3<f64>) {
        let geoms = self.geometries(p);
        for (g, latch) in geoms.iter().zip(self.latch.iter_mut()) {
            match g {
                Some(g) => {
                    if !latch.active {
                        latch.v0 = (-g.normal.dot(v)).max(V0_FLOOR);
                        latch.active = true;
                    }
                }
                None => latch.active = false,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chi_reproduces_the_restitution_of_a_point_mass() {
        for lambda in [0.1, 0.3, 0.5, 0.8, 0.95] {
            let chi = chi_for_restitution(lambda);
            assert!((restitution_of_chi(chi) - lambda).abs() < 1e-6, "{lambda}");
        }
        assert_eq!(chi_for_restitution(1.0), 0.0);
        assert!((restitution_of_chi(0.0) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn a_static_contact_is_a_pure_spring() {
        let s = Surface {
            normal: Vector3::z(),
            height: 0.0,
            material: ContactMaterial::new(1e4, 0.5, 0.3),
        };
        let mut env = Environment::new(EnvironmentKind::Surface(s));
        let p = Vector3::new(0.0, 0.0, -0.002);
        env.commit(&p, &Vector3::new(0.0, 0.0, -0.1));
        let c = env.evaluate(&p, &Vector3::zeros());
        assert!((c.force - Vector3::new(0.0, 0.0, 20.0)).norm() < 1e-9);
    }
}
