//! `auvms plot`: the paper's figures from `sweep --csv-dir` output.

use std::path::PathBuf;

use clap::Args;

use crate::lab::plot;

/// Draw the paper's Fig. 3, 5 and 6 as PNGs from `sweep --csv-dir` output.
///
/// fig3_forecasts.png: one-step forecasts of heave rate w and pitch rate q by AR(2),
/// AR(3) and AR(4) against the true motion over 5 s. fig5_position.png: the end effector's
/// x, y, z in the inertial frame, no prediction against AR(2) + MPC. fig6_errors.png:
/// distance from the target and angle error over time for none, last value and AR(2).
/// All at the smallest horizon >= 3 in the directory. After `sweep --task pile-raster`, also
/// task_coverage.png (the patch unrolled for each predictor: cleaned cells coloured by their
/// stand-off error, missed ones black) and task_tracking.png (the tool point's distance from
/// its reference over the path). Labels need a TrueType font (DejaVu
/// Sans, or AUVMS_FONT=/path/to/font.ttf).
#[derive(Args, Debug)]
pub struct PlotArgs {
    /// Directory written by `auvms sweep --csv-dir`.
    #[arg(long = "csv-dir", value_name = "DIR")]
    csv_dir: PathBuf,
    /// Directory for the PNGs.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

/// Runs `auvms plot`.
pub fn run(a: PlotArgs) -> anyhow::Result<()> {
    for p in plot::plot_dir(&a.csv_dir, &a.out)? {
        println!("wrote {}", p.display());
    }
    for p in crate::lab::task_plot::plot_task_dir(&a.csv_dir, &a.out)? {
        println!("wrote {}", p.display());
    }
    Ok(())
}
