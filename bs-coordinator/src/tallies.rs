//! What an evaluation adds up to: an episode's or an epoch's tallies ([`Totals`]), where
//! its error comes from ([`Diagnostics`], `metrics.csv`'s columns), the final evaluation's
//! row ([`FinalEvaluation`], `final_eval.csv`), and the score between straight flight and
//! the oracle.

/// Tallies of one episode, or of several added together: what an epoch's metrics are
/// computed from.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Totals {
    pub episodes: u64,
    pub slots: u64,
    pub error_sum_m: f64,
    pub sq_error_sum_m2: f64,
    pub reward_sum: f64,
    /// Reports sent, and those that missed their deadline.
    pub reports: u64,
    pub missed: u64,
    pub violations: u64,
    /// Every slot's error (m), in order: the median and percentiles come from these.
    pub errors_m: Vec<f64>,
    /// Squared errors and slots by the reports that arrived: [`DeliveredBucket`] order.
    pub sq_error_by_delivered: [f64; 3],
    pub slots_by_delivered: [u64; 3],
    /// The slots' predicted MSE `Tr((WᵀΣ⁻¹W)⁻¹)` at the truth, summed over the slots whose
    /// geometry had one.
    pub predicted_mse_sum_m2: f64,
    pub predicted_slots: u64,
    /// Distances summed over slots: the active UAV to the target, the passive UAVs (their
    /// mean) to the target and to the BS.
    pub active_to_target_sum_m: f64,
    pub passive_to_target_sum_m: f64,
    pub passive_to_bs_sum_m: f64,
    /// The passive UAVs' mean spectral efficiency on their report links (bit/s/Hz), summed
    /// over slots: Shannon's bound and the practical uplink's.
    pub shannon_sum_bps_hz: f64,
    pub cellular_sum_bps_hz: f64,
    /// The world's floor ([`armarl_sim_world::floor`]), summed over the slots (m²).
    pub floor_sum_m2: f64,
    /// The IMM's probability of its turn model, summed over the slots it estimated.
    pub turn_probability_sum: f64,
    pub turn_probability_slots: u64,
    /// Each episode's summed squared error (m²), in order: how many episodes set the mean.
    pub episode_sq_errors_m2: Vec<f64>,
}

/// The share of the episodes whose squared errors [`Diagnostics::worst_share`] sums.
pub const WORST_EPISODES: f64 = 0.05;

/// The slots' classes by how many reports reached the BS.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeliveredBucket {
    /// Four or more: over-determined.
    FourOrMore = 0,
    /// Exactly three: determined, no redundancy.
    Three = 1,
    /// Two or fewer: the least squares cannot position.
    TwoOrFewer = 2,
}

impl DeliveredBucket {
    pub fn of(delivered: usize) -> Self {
        match delivered {
            0..=2 => Self::TwoOrFewer,
            3 => Self::Three,
            _ => Self::FourOrMore,
        }
    }
}

/// The `q`-quantile (0 ≤ q ≤ 1) of `values` by linear interpolation between order
/// statistics (numpy's default); NaN for no values.
pub fn quantile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let pos = q.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
}

impl Totals {
    /// Adds another set of tallies (an episode's to an epoch's).
    pub fn add(&mut self, o: &Totals) {
        self.episodes += o.episodes;
        self.slots += o.slots;
        self.error_sum_m += o.error_sum_m;
        self.sq_error_sum_m2 += o.sq_error_sum_m2;
        self.reward_sum += o.reward_sum;
        self.reports += o.reports;
        self.missed += o.missed;
        self.violations += o.violations;
        self.errors_m.extend_from_slice(&o.errors_m);
        for b in 0..3 {
            self.sq_error_by_delivered[b] += o.sq_error_by_delivered[b];
            self.slots_by_delivered[b] += o.slots_by_delivered[b];
        }
        self.predicted_mse_sum_m2 += o.predicted_mse_sum_m2;
        self.predicted_slots += o.predicted_slots;
        self.active_to_target_sum_m += o.active_to_target_sum_m;
        self.passive_to_target_sum_m += o.passive_to_target_sum_m;
        self.passive_to_bs_sum_m += o.passive_to_bs_sum_m;
        self.shannon_sum_bps_hz += o.shannon_sum_bps_hz;
        self.cellular_sum_bps_hz += o.cellular_sum_bps_hz;
        self.floor_sum_m2 += o.floor_sum_m2;
        self.turn_probability_sum += o.turn_probability_sum;
        self.turn_probability_slots += o.turn_probability_slots;
        self.episode_sq_errors_m2
            .extend_from_slice(&o.episode_sq_errors_m2);
    }

    fn per_slot(&self, sum: f64) -> f64 {
        sum / self.slots.max(1) as f64
    }

    pub fn mean_error_m(&self) -> f64 {
        self.per_slot(self.error_sum_m)
    }

    pub fn mse_m2(&self) -> f64 {
        self.per_slot(self.sq_error_sum_m2)
    }

    pub fn mean_reward(&self) -> f64 {
        self.per_slot(self.reward_sum)
    }

    /// Share of the reports that missed their deadline.
    pub fn miss_rate(&self) -> f64 {
        self.missed as f64 / self.reports.max(1) as f64
    }

    pub fn violations_per_episode(&self) -> f64 {
        self.violations as f64 / self.episodes.max(1) as f64
    }

    /// The `q`-quantile of the per-slot error (m).
    pub fn error_quantile_m(&self, q: f64) -> f64 {
        quantile(&self.errors_m, q)
    }

    /// MSE (m²) over the slots of one class; NaN when there was none.
    pub fn mse_by_delivered_m2(&self, b: DeliveredBucket) -> f64 {
        let n = self.slots_by_delivered[b as usize];
        if n == 0 {
            f64::NAN
        } else {
            self.sq_error_by_delivered[b as usize] / n as f64
        }
    }

    /// Share of the slots in one class.
    pub fn share_by_delivered(&self, b: DeliveredBucket) -> f64 {
        self.slots_by_delivered[b as usize] as f64 / self.slots.max(1) as f64
    }

    /// Mean predicted MSE of the slots' geometry at the truth (m²); NaN when none had one.
    pub fn predicted_mse_m2(&self) -> f64 {
        if self.predicted_slots == 0 {
            f64::NAN
        } else {
            self.predicted_mse_sum_m2 / self.predicted_slots as f64
        }
    }

    pub fn active_to_target_m(&self) -> f64 {
        self.per_slot(self.active_to_target_sum_m)
    }

    pub fn passive_to_target_m(&self) -> f64 {
        self.per_slot(self.passive_to_target_sum_m)
    }

    pub fn passive_to_bs_m(&self) -> f64 {
        self.per_slot(self.passive_to_bs_sum_m)
    }

    pub fn shannon_bps_hz(&self) -> f64 {
        self.per_slot(self.shannon_sum_bps_hz)
    }

    pub fn cellular_bps_hz(&self) -> f64 {
        self.per_slot(self.cellular_sum_bps_hz)
    }

    /// The mean floor over the slots (m²); NaN without a slot.
    pub fn floor_mse_m2(&self) -> f64 {
        if self.slots == 0 {
            f64::NAN
        } else {
            self.per_slot(self.floor_sum_m2)
        }
    }

    /// The IMM's mean probability of its turn model; NaN for another estimator.
    pub fn turn_probability(&self) -> f64 {
        if self.turn_probability_slots == 0 {
            f64::NAN
        } else {
            self.turn_probability_sum / self.turn_probability_slots as f64
        }
    }

    /// The share of the summed squared error that the worst `share` of the episodes
    /// carry (at least one episode); NaN without an error.
    pub fn worst_episodes_share(&self, share: f64) -> f64 {
        let mut e = self.episode_sq_errors_m2.clone();
        let total: f64 = e.iter().sum();
        if e.is_empty() || total.is_nan() || total <= 0.0 {
            return f64::NAN;
        }
        e.sort_by(|a, b| b.total_cmp(a));
        let worst = ((share * e.len() as f64).ceil() as usize).clamp(1, e.len());
        e[..worst].iter().sum::<f64>() / total
    }
}

/// Where an evaluation's error comes from: `metrics.csv`'s diagnostic columns, in
/// [`Diagnostics::HEADER`] order. NaN where a class had no slot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diagnostics {
    pub error_median_m: f64,
    pub error_p95_m: f64,
    /// MSE (m²) and share of the slots with 4 or more, exactly 3, and 2 or fewer reports.
    pub mse_4plus_m2: f64,
    pub mse_3_m2: f64,
    pub mse_2minus_m2: f64,
    pub share_4plus: f64,
    pub share_3: f64,
    pub share_2minus: f64,
    /// Mean `Tr((WᵀΣ⁻¹W)⁻¹)` of all the slot's reports at the truth (m²): what the geometry
    /// allowed, whatever the estimator did.
    pub predicted_mse_m2: f64,
    pub active_to_target_m: f64,
    pub passive_to_target_m: f64,
    pub passive_to_bs_m: f64,
    /// The passive UAVs' mean spectral efficiency on their report links (bit/s/Hz):
    /// Shannon's `log2(1 + γ)` and the practical uplink's (3GPP TR 36.942, Annex A.2). NaN
    /// when read from a file written before they were measured.
    pub shannon_bps_hz: f64,
    pub cellular_bps_hz: f64,
    /// The mean floor of any estimator (m²): the posterior Cramér–Rao bound of the target's
    /// position given the reports delivered so far ([`armarl_sim_world::floor`]), and the
    /// estimator's efficiency against it, MSE ÷ floor (≥ 1).
    pub floor_mse_m2: f64,
    pub mse_over_floor: f64,
    /// The IMM's mean probability of its coordinated-turn model (NaN for another
    /// estimator).
    pub turn_probability: f64,
    /// The share of the summed squared error carried by the worst 5 % of the episodes (at
    /// least one): near 0.05 when every episode errs alike, near 1 when a few set the mean.
    pub worst_share: f64,
}

impl Diagnostics {
    pub const HEADER: &'static str = "error_median_m,error_p95_m,mse_4plus_m2,mse_3_m2,mse_2minus_m2,share_4plus,share_3,share_2minus,predicted_mse_m2,active_to_target_m,passive_to_target_m,passive_to_bs_m,shannon_bps_hz,cellular_bps_hz,floor_mse_m2,mse_over_floor,turn_probability,worst5pct_share";

    pub fn of(t: &Totals) -> Self {
        use DeliveredBucket::*;
        Self {
            error_median_m: t.error_quantile_m(0.5),
            error_p95_m: t.error_quantile_m(0.95),
            mse_4plus_m2: t.mse_by_delivered_m2(FourOrMore),
            mse_3_m2: t.mse_by_delivered_m2(Three),
            mse_2minus_m2: t.mse_by_delivered_m2(TwoOrFewer),
            share_4plus: t.share_by_delivered(FourOrMore),
            share_3: t.share_by_delivered(Three),
            share_2minus: t.share_by_delivered(TwoOrFewer),
            predicted_mse_m2: t.predicted_mse_m2(),
            active_to_target_m: t.active_to_target_m(),
            passive_to_target_m: t.passive_to_target_m(),
            passive_to_bs_m: t.passive_to_bs_m(),
            shannon_bps_hz: t.shannon_bps_hz(),
            cellular_bps_hz: t.cellular_bps_hz(),
            floor_mse_m2: t.floor_mse_m2(),
            mse_over_floor: t.mse_m2() / t.floor_mse_m2(),
            turn_probability: t.turn_probability(),
            worst_share: t.worst_episodes_share(WORST_EPISODES),
        }
    }

    /// The values in [`Self::HEADER`] order, comma-separated.
    pub fn csv(&self) -> String {
        [
            self.error_median_m,
            self.error_p95_m,
            self.mse_4plus_m2,
            self.mse_3_m2,
            self.mse_2minus_m2,
            self.share_4plus,
            self.share_3,
            self.share_2minus,
            self.predicted_mse_m2,
            self.active_to_target_m,
            self.passive_to_target_m,
            self.passive_to_bs_m,
            self.shannon_bps_hz,
            self.cellular_bps_hz,
            self.floor_mse_m2,
            self.mse_over_floor,
            self.turn_probability,
            self.worst_share,
        ]
        .map(|v| v.to_string())
        .join(",")
    }
}

/// The final evaluation's figures: `final_eval.csv`'s one row (and a reference policy's,
/// on the same episodes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FinalEvaluation {
    pub episodes: u64,
    pub slots: u64,
    pub mean_error_m: f64,
    pub mse_m2: f64,
    pub error_p99_m: f64,
    pub deadline_miss_rate: f64,
    pub violations_per_episode: f64,
    pub diagnostics: Diagnostics,
}

impl FinalEvaluation {
    pub fn of(t: &Totals) -> Self {
        Self {
            episodes: t.episodes,
            slots: t.slots,
            mean_error_m: t.mean_error_m(),
            mse_m2: t.mse_m2(),
            error_p99_m: t.error_quantile_m(0.99),
            deadline_miss_rate: t.miss_rate(),
            violations_per_episode: t.violations_per_episode(),
            diagnostics: Diagnostics::of(t),
        }
    }

    pub fn header() -> String {
        format!(
            "episodes,slots,mean_error_m,mse_m2,error_p99_m,deadline_miss_rate,violations_per_episode,{}",
            Diagnostics::HEADER
        )
    }

    /// Reads what [`Self::csv`] wrote (columns found by name); `None` for another text.
    pub fn parse(text: &str) -> Option<Self> {
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next()?.split(',').collect();
        let row: Vec<f64> = lines
            .next()?
            .split(',')
            .map(|v| v.parse().ok())
            .collect::<Option<_>>()?;
        if row.len() != header.len() {
            return None;
        }
        let get = |name: &str| header.iter().position(|h| *h == name).map(|i| row[i]);
        Some(Self {
            episodes: get("episodes")? as u64,
            slots: get("slots")? as u64,
            mean_error_m: get("mean_error_m")?,
            mse_m2: get("mse_m2")?,
            error_p99_m: get("error_p99_m")?,
            deadline_miss_rate: get("deadline_miss_rate")?,
            violations_per_episode: get("violations_per_episode")?,
            diagnostics: Diagnostics {
                error_median_m: get("error_median_m")?,
                error_p95_m: get("error_p95_m")?,
                mse_4plus_m2: get("mse_4plus_m2")?,
                mse_3_m2: get("mse_3_m2")?,
                mse_2minus_m2: get("mse_2minus_m2")?,
                share_4plus: get("share_4plus")?,
                share_3: get("share_3")?,
                share_2minus: get("share_2minus")?,
                predicted_mse_m2: get("predicted_mse_m2")?,
                active_to_target_m: get("active_to_target_m")?,
                passive_to_target_m: get("passive_to_target_m")?,
                passive_to_bs_m: get("passive_to_bs_m")?,
                shannon_bps_hz: get("shannon_bps_hz").unwrap_or(f64::NAN),
                cellular_bps_hz: get("cellular_bps_hz").unwrap_or(f64::NAN),
                floor_mse_m2: get("floor_mse_m2").unwrap_or(f64::NAN),
                mse_over_floor: get("mse_over_floor").unwrap_or(f64::NAN),
                turn_probability: get("turn_probability").unwrap_or(f64::NAN),
                worst_share: get("worst5pct_share").unwrap_or(f64::NAN),
            },
        })
    }

    /// The header and the row, each ending in a newline.
    pub fn csv(&self) -> String {
        format!(
            "{}\n{},{},{},{},{},{},{},{}\n",
            Self::header(),
            self.episodes,
            self.slots,
            self.mean_error_m,
            self.mse_m2,
            self.error_p99_m,
            self.deadline_miss_rate,
            self.violations_per_episode,
            self.diagnostics.csv()
        )
    }
}

/// The score of a scheme's MSE on the scale from flying straight on (0) to the oracle (1):
/// `(MSE_straight − MSE) / (MSE_straight − MSE_oracle)`. Below 0 is worse than straight
/// flight. NaN when the oracle is not better than straight flight (the scale has no length).
pub fn score(mse: f64, straight_mse: f64, oracle_mse: f64) -> f64 {
    let span = straight_mse - oracle_mse;
    if span > 0.0 {
        (straight_mse - mse) / span
    } else {
        f64::NAN
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn evaluation() -> FinalEvaluation {
        let mut t = Totals {
            episodes: 2,
            slots: 4,
            error_sum_m: 8.0,
            sq_error_sum_m2: 20.0,
            reports: 16,
            missed: 2,
            errors_m: vec![1.0, 2.0, 2.0, 3.0],
            shannon_sum_bps_hz: 6.0,
            cellular_sum_bps_hz: 2.0,
            floor_sum_m2: 8.0,
            turn_probability_sum: 1.0,
            turn_probability_slots: 4,
            episode_sq_errors_m2: vec![5.0, 15.0],
            ..Totals::default()
        };
        t.slots_by_delivered = [4, 0, 0];
        t.sq_error_by_delivered = [20.0, 0.0, 0.0];
        FinalEvaluation::of(&t)
    }

    #[test]
    fn the_final_evaluation_reads_back_what_it_wrote() {
        let e = evaluation();
        assert_eq!(e.diagnostics.shannon_bps_hz, 1.5);
        assert_eq!(e.diagnostics.cellular_bps_hz, 0.5);
        let back = FinalEvaluation::parse(&e.csv()).expect("its own csv parses");
        assert_eq!(back.mse_m2, 5.0);
        assert_eq!(back.diagnostics.shannon_bps_hz, 1.5);
        assert_eq!(back.diagnostics.cellular_bps_hz, 0.5);
    }

    #[test]
    fn a_final_evaluation_written_before_the_link_columns_reads_them_as_nan() {
        let text = evaluation().csv();
        let (header, row) = text.trim_end().split_once('\n').unwrap();
        // The link columns and the four after them (floor, efficiency, turn, tail).
        let keep = |line: &str| -> String {
            let v: Vec<&str> = line.split(',').collect();
            v[..v.len() - 6].join(",")
        };
        let old = format!("{}\n{}\n", keep(header), keep(row));
        assert!(!old.contains("shannon") && !old.contains("floor"), "{old}");
        let e = FinalEvaluation::parse(&old).expect("an older file parses");
        assert_eq!(e.mse_m2, 5.0);
        let d = e.diagnostics;
        assert!(d.shannon_bps_hz.is_nan() && d.cellular_bps_hz.is_nan());
        assert!(d.floor_mse_m2.is_nan() && d.mse_over_floor.is_nan() && d.worst_share.is_nan());
    }

    #[test]
    fn the_floor_the_turn_model_and_the_worst_episodes_share_are_read_back() {
        let e = evaluation();
        // The floor's sum 8 m² over 4 slots is 2 m²; the MSE 5 m² is 2.5 times it.
        assert_eq!(
            (e.diagnostics.floor_mse_m2, e.diagnostics.mse_over_floor),
            (2.0, 2.5)
        );
        assert_eq!(e.diagnostics.turn_probability, 0.25);
        // Two episodes: the worst 5 % is one, with 15 of the 20 m².
        assert_eq!(e.diagnostics.worst_share, 0.75);
        let (d, back) = (
            e.diagnostics,
            FinalEvaluation::parse(&e.csv()).unwrap().diagnostics,
        );
        assert_eq!(
            (
                back.floor_mse_m2,
                back.mse_over_floor,
                back.turn_probability,
                back.worst_share
            ),
            (
                d.floor_mse_m2,
                d.mse_over_floor,
                d.turn_probability,
                d.worst_share
            )
        );
        // Forty equal episodes: the worst two carry their 5 %.
        let t = Totals {
            episode_sq_errors_m2: vec![3.0; 40],
            ..Totals::default()
        };
        assert!((t.worst_episodes_share(WORST_EPISODES) - 0.05).abs() < 1e-12);
        assert!(
            Totals::default()
                .worst_episodes_share(WORST_EPISODES)
                .is_nan()
        );
        assert!(Totals::default().turn_probability().is_nan());
    }
}
