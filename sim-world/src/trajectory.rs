//! The target's three trajectory shapes, with their speed and random turns.
//!
//! Each shape is a heading law over the shape time `s` (slots since the start), applied on
//! top of a reference heading `ψ_ref`:
//! - `c_line`: `ψ = ψ_ref + s·Δ`, with `Δ = 2·asin(vΔt / 2R)`: every slot's chord has
//!   length `vΔt` and every point lies on the circle of radius `R`;
//! - `uniform_circle`: the same law for the horizontal speed `√(v² − c²)` on radius `R`,
//!   climbing `cΔt` per slot;
//! - `s_line`: `ψ = ψ_ref + A·sin(2π sΔt / P)`, level.
//!
//! All shapes turn left (counter-clockwise seen from above). With uncertainty `p`, each
//! slot the target first turns `ψ_ref` left by the turn angle with probability `p/2`, right
//! with `p/2`; the shape continues from the new reference.

use armarl_protocol::config::{Target, Trajectory};
use serde::{Deserialize, Serialize};

use crate::motion::Vec3;
use crate::units::wrap_angle;

/// A random turn the target took in a slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Turn {
    None,
    Left,
    Right,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TargetState {
    pub position: Vec3,
    /// Reference heading ψ_ref (rad).
    pub reference_heading: f64,
    /// Slots flown so far.
    pub slot: u64,
    /// The random turn of the last slot.
    pub last_turn: Turn,
}

impl TargetState {
    /// The target at its start, heading 0 (along +x).
    pub fn start(position: Vec3) -> Self {
        Self {
            position,
            reference_heading: 0.0,
            slot: 0,
            last_turn: Turn::None,
        }
    }
}

/// The target's motion law, derived once from the config.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetMotion {
    shape: Trajectory,
    speed: f64,
    dt: f64,
    uncertainty: f64,
    turn: f64,
    /// Heading change per slot of the arc shapes (rad).
    arc_step: f64,
    /// Horizontal and vertical distance per slot.
    horizontal: f64,
    vertical: f64,
    s_amplitude: f64,
    s_period: f64,
}

impl TargetMotion {
    pub fn new(target: &Target, dt: f64) -> Self {
        let (horizontal_speed, vertical_speed, radius) = match target.trajectory {
            Trajectory::CLine => (target.speed_mps, 0.0, target.c_line_radius_m),
            Trajectory::UniformCircle => (
                (target.speed_mps.powi(2) - target.circle_climb_mps.powi(2))
                    .max(0.0)
                    .sqrt(),
                target.circle_climb_mps,
                target.circle_radius_m,
            ),
            Trajectory::SLine => (target.speed_mps, 0.0, f64::INFINITY),
        };
        let horizontal = horizontal_speed * dt;
        Self {
            shape: target.trajectory,
            speed: target.speed_mps,
            dt,
            uncertainty: target.uncertainty,
            turn: target.turn_deg.to_radians(),
            arc_step: 2.0 * (horizontal / (2.0 * radius)).clamp(-1.0, 1.0).asin(),
            horizontal,
            vertical: vertical_speed * dt,
            s_amplitude: target.s_line_amplitude_deg.to_radians(),
            s_period: target.s_line_period_s,
        }
    }

    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// The target's velocity at its start, heading 0 (m/s).
    pub fn start_velocity(&self) -> Vec3 {
        Vec3::new(self.horizontal, 0.0, self.vertical) / self.dt
    }

    /// The probability `p` of a random turn per slot.
    pub fn uncertainty(&self) -> f64 {
        self.uncertainty
    }

    /// The turn taken for a uniform draw `u ∈ [0, 1)`.
    pub fn turn_for(&self, u: f64) -> Turn {
        if u < self.uncertainty / 2.0 {
            Turn::Left
        } else if u < self.uncertainty {
            Turn::Right
        } else {
            Turn::None
        }
    }

    /// The heading of slot `s`'s step for reference heading `reference`.
    pub fn heading(&self, reference: f64, s: u64) -> f64 {
        let s = s as f64;
        let offset = match self.shape {
            Trajectory::CLine | Trajectory::UniformCircle => s * self.arc_step,
            Trajectory::SLine => {
                self.s_amplitude * (std::f64::consts::TAU * s * self.dt / self.s_period).sin()
            }
        };
        wrap_angle(reference + offset)
    }

    /// One slot: the random turn for draw `u`, then the shape's step.
    pub fn step(&self, state: &TargetState, u: f64) -> TargetState {
        let turn = self.turn_for(u);
        let reference = wrap_angle(
            state.reference_heading
                + match turn {
                    Turn::None => 0.0,
                    Turn::Left => self.turn,
                    Turn::Right => -self.turn,
                },
        );
        let h = self.heading(reference, state.slot);
        TargetState {
            position: state.position
                + Vec3::new(
                    self.horizontal * h.cos(),
                    self.horizontal * h.sin(),
                    self.vertical,
                ),
            reference_heading: reference,
            slot: state.slot + 1,
            last_turn: turn,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use armarl_protocol::RunConfig;
    use rand::{Rng, SeedableRng};

    fn motion(shape: Trajectory, speed: f64, uncertainty: f64) -> TargetMotion {
        let mut t = RunConfig::default_preset().target;
        t.trajectory = shape;
        t.speed_mps = speed;
        t.uncertainty = uncertainty;
        TargetMotion::new(&t, 1.0)
    }

    fn fly(m: &TargetMotion, slots: usize, seed: u64) -> Vec<TargetState> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut s = TargetState::start(Vec3::new(500.0, 600.0, 500.0));
        let mut out = vec![s];
        for _ in 0..slots {
            s = m.step(&s, rng.random());
            out.push(s);
        }
        out
    }

    const SHAPES: [Trajectory; 3] = [
        Trajectory::CLine,
        Trajectory::UniformCircle,
        Trajectory::SLine,
    ];

    #[test]
    fn speed_is_held_at_every_slot() {
        for shape in SHAPES {
            for speed in [5.0, 10.0, 15.0] {
                for p in [0.0, 0.4] {
                    let path = fly(&motion(shape, speed, p), 200, 3);
                    for w in path.windows(2) {
                        let d = (w[1].position - w[0].position).norm();
                        assert!((d - speed).abs() < 1e-9, "{shape:?} v={speed} p={p}: {d}");
                    }
                }
            }
        }
    }

    /// Centre of the circle through three points of the horizontal plane.
    fn circumcentre(a: Vec3, b: Vec3, c: Vec3) -> (f64, f64) {
        let d = 2.0 * (a.x * (b.y - c.y) + b.x * (c.y - a.y) + c.x * (a.y - b.y));
        let sq = |p: Vec3| p.x * p.x + p.y * p.y;
        let ux = (sq(a) * (b.y - c.y) + sq(b) * (c.y - a.y) + sq(c) * (a.y - b.y)) / d;
        let uy = (sq(a) * (c.x - b.x) + sq(b) * (a.x - c.x) + sq(c) * (b.x - a.x)) / d;
        (ux, uy)
    }

    #[test]
    fn c_line_without_uncertainty_is_the_arc() {
        let path = fly(&motion(Trajectory::CLine, 5.0, 0.0), 400, 1);
        let (cx, cy) = circumcentre(path[0].position, path[1].position, path[2].position);
        // Turning left from heading +x: the centre lies on the +y side.
        assert!(cy > 600.0);
        for s in &path {
            let r = ((s.position.x - cx).powi(2) + (s.position.y - cy).powi(2)).sqrt();
            assert!((r - 300.0).abs() < 1e-6, "radius {r}");
            assert_eq!(s.position.z, 500.0);
            assert_eq!(s.last_turn, Turn::None);
        }
        assert_eq!(
            path[1].position,
            Vec3::new(505.0, 600.0, 500.0),
            "first step along +x"
        );
    }

    #[test]
    fn uniform_circle_without_uncertainty_is_the_helix() {
        let path = fly(&motion(Trajectory::UniformCircle, 5.0, 0.0), 300, 1);
        let (cx, cy) = circumcentre(path[0].position, path[1].position, path[2].position);
        for (i, s) in path.iter().enumerate() {
            let r = ((s.position.x - cx).powi(2) + (s.position.y - cy).powi(2)).sqrt();
            assert!((r - 100.0).abs() < 1e-6, "radius {r}");
            assert!((s.position.z - (500.0 + 0.5 * i as f64)).abs() < 1e-9);
        }
    }

    #[test]
    fn s_line_without_uncertainty_swings_its_heading() {
        let m = motion(Trajectory::SLine, 5.0, 0.0);
        let path = fly(&m, 100, 1);
        for (i, w) in path.windows(2).enumerate() {
            let d = w[1].position - w[0].position;
            let expected = 60f64.to_radians() * (std::f64::consts::TAU * i as f64 / 10.0).sin();
            assert!((d.y.atan2(d.x) - expected).abs() < 1e-9, "slot {i}");
            assert_eq!(w[1].position.z, 500.0);
        }
        // After a whole period the net direction is +x: y returns to its start.
        assert!((path[10].position.y - 600.0).abs() < 1e-9);
    }

    #[test]
    fn uncertainty_turns_in_about_p_of_the_slots() {
        for p in [0.1, 0.2, 0.4] {
            let n = 100_000;
            let path = fly(&motion(Trajectory::CLine, 5.0, p), n, 11);
            let left = path.iter().filter(|s| s.last_turn == Turn::Left).count() as f64;
            let right = path.iter().filter(|s| s.last_turn == Turn::Right).count() as f64;
            // 5 standard deviations of a binomial count.
            let tol = 5.0 * (n as f64 * p * (1.0 - p)).sqrt();
            assert!(
                ((left + right) - p * n as f64).abs() < tol,
                "p={p}: {}",
                left + right
            );
            assert!((left - right).abs() < tol, "left {left} right {right}");
        }
    }

    #[test]
    fn a_turn_adds_to_the_reference_heading() {
        let m = motion(Trajectory::SLine, 5.0, 1.0);
        let s = TargetState::start(Vec3::new(0.0, 0.0, 100.0));
        let left = m.step(&s, 0.1);
        assert_eq!(left.last_turn, Turn::Left);
        assert!((left.reference_heading - 90f64.to_radians()).abs() < 1e-12);
        assert!((left.position - Vec3::new(0.0, 5.0, 100.0)).norm() < 1e-9);
        let right = m.step(&s, 0.9);
        assert_eq!(right.last_turn, Turn::Right);
        assert!((right.position - Vec3::new(0.0, -5.0, 100.0)).norm() < 1e-9);
    }
}
