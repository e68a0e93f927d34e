//! Evaluation metrics of the 3DMatch / CoFiNet protocol: inlier ratio (IR),
//! feature-matching recall (FMR), registration recall (RR) via the 3DMatch
//! RMSE approximation, and rotation / translation errors (RRE / RTE).
//!
//! Transforms map source into target: `tgt = T * src`.

pub mod criterion;
pub mod metrics;
pub mod percentiles;
pub mod recall;
pub mod trajectory;

pub use criterion::PairKind;
pub use metrics::{
    INLIER_DISTANCE, INLIER_RATIO_THRESHOLD, RMSE_THRESHOLD, feature_matching_recall, inlier_ratio,
    registration_success, registration_success_cofinet_script, rmse_3dmatch, rmse_on_points, rre_deg, rte,
    transformation_error_3dmatch,
};
pub use percentiles::Percentiles;
pub use recall::{EvalThresholds, PairMetrics, RegistrationRecall, Summary};
