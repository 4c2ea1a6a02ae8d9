//! `armarl experiment NAME`: one of the paper's figures as a set of real training runs.
//!
//! A spec (`experiments/NAME.toml`) names a base run config, the series (one line of the
//! figure per value of a config key: the scheme, the trajectory …), for a sweep the x axis
//! (another config key and its values), and the number of seeds. Every (series, x, seed)
//! is one `armarl train` cluster. A finished run's small results — its resolved config,
//! `metrics.csv`, `comm.csv`, `summary.txt` — are kept under
//! `results/NAME/<hash of the resolved config>/`, and a run whose results are there (under
//! any experiment) is not run again: a sweep can be stopped and resumed on any machine.
//! Then the seeds are aggregated (mean, standard deviation, 95% confidence interval by
//! Student's t), plotted (PNG and SVG), and the spec's claims are measured.
//!
//! Modules: [`spec`] (the spec file and its points), [`runner`] (running the missing runs
//! and keeping their results), [`stop`] (SIGINT and SIGTERM: no run is lost), [`stats`]
//! (means and Student-t intervals), [`figures`] (the tables, the figure and the claims).

pub mod figures;
pub mod runner;
pub mod spec;
pub mod stats;
pub mod stop;
pub mod traffic;

pub use runner::{ExperimentOptions, ExperimentOutcome, Stopped, run};
pub use spec::{Kind, Point, Spec, show};
pub use stats::{Summary, group, t95};
