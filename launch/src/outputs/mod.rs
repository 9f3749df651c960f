//! What a session leaves in its run folder and how it is judged: the bus record and its
//! export, `summary.json` and `run.csv`, the figures, the verdict and the error budget.

pub mod error_budget;
pub mod figures;
pub mod record;
pub mod record_export;
pub mod summary;
pub mod verdict;
