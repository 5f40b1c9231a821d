//! `ulvio eval`: the errors of spec section 6 of an estimated trajectory against its ground
//! truth, read from KITTI or TUM pose files, as a table or one JSON object; and the table
//! `ulvio run` prints too.

use datasets::metrics::{odometry_errors, Align, OdometryErrors};
use datasets::trajectory::{pair, read_trajectory, PoseFormat, Trajectory};
use experiments::outln;
use std::path::PathBuf;

/// The options of `ulvio eval`.
#[derive(clap::Args)]
pub struct EvalArgs {
    /// Ground-truth poses: KITTI (12 numbers a line) or TUM (`timestamp tx ty tz qx qy qz qw`).
    #[arg(long)]
    pub gt: PathBuf,
    /// Estimated poses, in either format. TUM against TUM pairs by timestamp (nearest within
    /// 0.01 s, as evo does); otherwise line by line, and the counts must agree.
    #[arg(long)]
    pub est: PathBuf,
    /// How the estimate is aligned to the ground truth for the ATE: none, se3 or sim3
    /// (Umeyama, as evo's -a and -a --correct_scale).
    #[arg(long, default_value = "none")]
    pub align: Align,
    /// Read both files in this format (kitti or tum) instead of telling it by their columns.
    #[arg(long)]
    pub format: Option<PoseFormat>,
    /// Print one JSON object with the keys t_rel, r_rel, t_rmse, r_rmse and ate.
    #[arg(long)]
    pub json: bool,
}

type Error = Box<dyn std::error::Error>;

/// A number for JSON: `null` when it is not finite (or absent).
fn json_number(v: Option<f64>) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x}"),
        _ => "null".into(),
    }
}

/// The errors as one JSON object, full precision.
pub fn to_json(e: &OdometryErrors) -> String {
    format!(
        "{{\"t_rel\": {}, \"r_rel\": {}, \"t_rmse\": {}, \"r_rmse\": {}, \"ate\": {}}}",
        json_number(e.t_rel),
        json_number(e.r_rel),
        json_number(Some(e.t_rmse)),
        json_number(Some(e.r_rmse)),
        json_number(Some(e.ate)),
    )
}

/// Prints the errors of each row as a table; a row without errors prints `why` instead.
pub fn print_table(
    align: Align,
    rows: &[(&str, Result<OdometryErrors, &str>)],
) -> Result<(), experiments::out::StdoutError> {
    let ate = format!("ATE {align} (m)");
    outln!(
        "{:<15} {:>10} {:>18} {:>11} {:>13} {:>13}",
        "",
        "t_rel (%)",
        "r_rel (deg/100 m)",
        "t_rmse (m)",
        "r_rmse (deg)",
        ate
    )?;
    let rel = |v: Option<f64>| v.map_or("-".into(), |x| format!("{x:.4}"));
    for (name, row) in rows {
        match row {
            Ok(e) => outln!(
                "{name:<15} {:>10} {:>18} {:>11.6} {:>13.6} {:>13.4}",
                rel(e.t_rel),
                rel(e.r_rel),
                e.t_rmse,
                e.r_rmse,
                e.ate
            )?,
            Err(why) => outln!("{name:<15} {why}")?,
        }
    }
    Ok(())
}

fn describe(t: &Trajectory) -> String {
    format!(
        "{} ({}, {} poses)",
        t.path.display(),
        t.format,
        t.poses.len()
    )
}

/// Reads both files, pairs them and prints their errors.
pub fn run(a: &EvalArgs) -> Result<(), Error> {
    let gt = read_trajectory(&a.gt, a.format)?;
    let est = read_trajectory(&a.est, a.format)?;
    let p = pair(&gt, &est)?;
    let e = odometry_errors(&p.est, &p.gt, a.align);
    if a.json {
        outln!("{}", to_json(&e))?;
        return Ok(());
    }
    outln!("ground truth  {}", describe(&gt))?;
    outln!("estimate      {}", describe(&est))?;
    outln!("{} poses paired", p.gt.len())?;
    if e.t_rel.is_none() {
        outln!("(no segment of 100 m or more fits: t_rel and r_rel need one)")?;
    }
    print_table(a.align, &[("estimate", Ok(e))])?;
    Ok(())
}
