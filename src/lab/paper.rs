//! The paper's Table 2 (Woolfrey, Liu, Carmichael, ICRA 2016), quoted beside the project's
//! figures, never used as a target.

/// One row: horizon, predictor, mean and std of position error (mm), of angle error (deg).
pub type PaperRow = (usize, &'static str, f64, f64, f64, f64);

/// Table 2 as printed.
pub const TABLE_2: [PaperRow; 15] = [
    (1, "none", 16.78, 5.98, 4.54, 2.24),
    (1, "last", 10.50, 4.35, 4.82, 2.34),
    (1, "ar2", 9.46, 4.06, 4.58, 2.24),
    (1, "ar3", 9.50, 4.11, 4.61, 2.25),
    (1, "ar4", 9.44, 4.01, 4.56, 2.24),
    (3, "none", 14.01, 5.14, 1.63, 1.09),
    (3, "last", 5.99, 2.29, 1.63, 1.31),
    (3, "ar2", 2.07, 1.68, 0.73, 0.67),
    (3, "ar3", 2.07, 1.64, 0.74, 0.68),
    (3, "ar4", 2.23, 1.65, 0.69, 0.64),
    (5, "none", 14.07, 5.13, 1.80, 1.14),
    (5, "last", 5.86, 2.21, 1.57, 1.24),
    (5, "ar2", 1.98, 1.36, 0.69, 0.50),
    (5, "ar3", 2.00, 1.31, 0.72, 0.55),
    (5, "ar4", 2.36, 2.05, 0.77, 0.56),
];

/// The paper's row for a horizon and predictor, if it has one.
pub fn lookup(horizon: usize, predictor: &str) -> Option<&'static PaperRow> {
    TABLE_2.iter().find(|r| r.0 == horizon && r.1 == predictor)
}
