//! The constraints of eq. optimization: deadline (a), distance to the target (e), distance
//! between controlled UAVs (f), and the world box. (b)–(d) hold by construction of the
//! action set.

use armarl_protocol::config::{Constraints, Geometry};
use serde::{Deserialize, Serialize};

use crate::motion::Vec3;

/// The violations of one slot, counted per kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Violations {
    /// Reports that missed the deadline (a).
    pub deadline: u32,
    /// Controlled UAVs closer than `L_min` or farther than `L_max` from the target (e).
    pub target_distance: u32,
    /// Pairs of controlled UAVs closer than `L_min` or farther than `L_max` (f).
    pub separation: u32,
    /// Controlled UAVs outside the world box.
    pub out_of_box: u32,
}

impl Violations {
    pub fn total(&self) -> u32 {
        self.deadline + self.target_distance + self.separation + self.out_of_box
    }
}

/// Distance limits and the world box.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConstraintSet {
    pub l_min: f64,
    pub l_max: f64,
    pub box_min: Vec3,
    pub box_max: Vec3,
}

impl ConstraintSet {
    pub fn new(c: &Constraints, g: &Geometry) -> Self {
        Self {
            l_min: c.l_min_m,
            l_max: c.l_max_m,
            box_min: Vec3::from(g.box_min),
            box_max: Vec3::from(g.box_max),
        }
    }

    fn outside_range(&self, d: f64) -> bool {
        d < self.l_min || d > self.l_max
    }

    /// Counts (e), (f) and box violations of the controlled UAVs at `uavs` with the target at
    /// `target`; the caller adds the deadline misses.
    pub fn check(&self, uavs: &[Vec3], target: Vec3) -> Violations {
        let mut v = Violations::default();
        for (i, q) in uavs.iter().enumerate() {
            if self.outside_range((q - target).norm()) {
                v.target_distance += 1;
            }
            for other in &uavs[i + 1..] {
                if self.outside_range((q - other).norm()) {
                    v.separation += 1;
                }
            }
            let inside = (0..3).all(|a| q[a] >= self.box_min[a] && q[a] <= self.box_max[a]);
            if !inside {
                v.out_of_box += 1;
            }
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use armarl_protocol::RunConfig;

    fn set() -> ConstraintSet {
        let c = RunConfig::default_preset();
        ConstraintSet::new(&c.constraints, &c.geometry)
    }

    #[test]
    fn initial_geometry_violates_nothing() {
        let c = RunConfig::default_preset();
        let mut uavs = vec![Vec3::from(c.geometry.active_start)];
        uavs.extend(c.geometry.passive_start.iter().map(|p| Vec3::from(*p)));
        let v = set().check(&uavs, Vec3::from(c.geometry.target_start));
        assert_eq!(v, Violations::default());
    }

    #[test]
    fn target_distance_limits() {
        let s = set();
        let t = Vec3::new(500.0, 500.0, 500.0);
        // 19 m (< L_min), 20 m (= L_min, allowed), 1000 m (allowed), 1001 m (> L_max).
        let uavs = [
            t + Vec3::new(19.0, 0.0, 0.0),
            t + Vec3::new(0.0, 20.0, 0.0),
            t + Vec3::new(0.0, 0.0, 0.0) + Vec3::new(-500.0, 0.0, 0.0),
        ];
        let v = s.check(&uavs, t);
        assert_eq!(v.target_distance, 1);
        let far = [Vec3::new(0.0, 0.0, 20.0), Vec3::new(1001.0, 0.0, 20.0)];
        let v = s.check(&far, Vec3::new(0.0, 0.0, 20.0));
        assert_eq!(v.target_distance, 2, "one at distance 0, one at 1001 m");
        assert_eq!(v.separation, 1, "the pair is 1001 m apart");
    }

    #[test]
    fn separation_counts_pairs() {
        let s = set();
        let t = Vec3::new(500.0, 500.0, 500.0);
        // Three UAVs within 10 m of each other: three pairs too close.
        let p = Vec3::new(600.0, 500.0, 500.0);
        let uavs = [
            p,
            p + Vec3::new(5.0, 0.0, 0.0),
            p + Vec3::new(0.0, 5.0, 0.0),
        ];
        let v = s.check(&uavs, t);
        assert_eq!(v.separation, 3);
        assert_eq!(v.target_distance, 0);
    }

    #[test]
    fn leaving_the_box_is_a_violation() {
        let s = set();
        let t = Vec3::new(500.0, 500.0, 500.0);
        let uavs = [
            Vec3::new(500.0, 500.0, 19.9),
            Vec3::new(500.0, 520.0, 1200.0),
        ];
        let v = s.check(&uavs, t);
        assert_eq!(
            v.out_of_box, 1,
            "z = 19.9 is below the floor, z = 1200 is on it"
        );
        assert_eq!(
            Violations { deadline: 2, ..v }.total(),
            2 + v.target_distance + v.separation + 1
        );
    }
}
