//! The odometry's output as an MCAP file that opens in Foxglove: JSON messages under
//! Foxglove's own schema names, so its 3D and plot panels read them without a plugin.
//!
//! Topics:
//! - `/ulvio/pose` (`foxglove.PoseInFrame`): each frame's pose, the camera relative to the
//!   first frame, in frame [`FRAME_ID`] (the first camera's axes: x right, y down, z forward);
//! - `/ulvio/trajectory` (`foxglove.PosesInFrame`): the whole path, written once when the file
//!   is finished (a path rewritten at every frame would grow the file with its square);
//! - `/ulvio/adaptation` (`ulvio.Adaptation`): the matched domain, the adaptation loss and
//!   whether a step was taken, each frame, for the plot panel.
//!
//! Message times are the frames' own stamps (the recording's image header stamps), so the file
//! lines up with the recording it came from.

use crate::error::{DataError, Result};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use vio_data::Pose;

/// The frame every pose is in: the first camera frame.
pub const FRAME_ID: &str = "ulvio_first_camera";

/// The topic of each frame's pose.
pub const POSE_TOPIC: &str = "/ulvio/pose";
/// The topic of the whole path.
pub const TRAJECTORY_TOPIC: &str = "/ulvio/trajectory";
/// The topic of the adaptation's state.
pub const ADAPTATION_TOPIC: &str = "/ulvio/adaptation";

const TIME: &str = r#"{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}}"#;
const POSE: &str = r#"{"type":"object","properties":{"position":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"orientation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}"#;

fn pose_in_frame_schema() -> String {
    format!(
        r#"{{"title":"foxglove.PoseInFrame","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"pose":{POSE}}}}}"#
    )
}

fn poses_in_frame_schema() -> String {
    format!(
        r#"{{"title":"foxglove.PosesInFrame","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"poses":{{"type":"array","items":{POSE}}}}}}}"#
    )
}

const ADAPTATION_SCHEMA: &str = r#"{"title":"ulvio.Adaptation","type":"object","properties":{"domain":{"type":"integer","description":"matched dictionary row, 0 the source"},"loss":{"type":"number","description":"L_TTA of the pair before its step"},"updated":{"type":"boolean","description":"whether the row took a step"}}}"#;

/// What the adaptation did on one frame, as `/ulvio/adaptation` carries it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Adaptation {
    /// The matched dictionary row (0: the source).
    pub domain: usize,
    /// The pair's adaptation loss.
    pub loss: f32,
    /// Whether the row took a step.
    pub updated: bool,
}

/// Writes the topics above into one MCAP file, frame by frame.
pub struct FoxgloveWriter {
    path: PathBuf,
    mcap: mcap::Writer<BufWriter<std::fs::File>>,
    pose: u16,
    trajectory: u16,
    adaptation: u16,
    seq: u32,
    poses: Vec<(f64, Pose)>,
}

/// `t` (s) as nanoseconds for MCAP's log time, 0 for a time before the epoch.
fn nanos(t: f64) -> u64 {
    if t.is_finite() && t > 0.0 {
        (t * 1e9).round() as u64
    } else {
        0
    }
}

fn time_json(t: f64) -> String {
    let ns = nanos(t);
    format!(
        r#"{{"sec":{},"nsec":{}}}"#,
        ns / 1_000_000_000,
        ns % 1_000_000_000
    )
}

/// A finite number as JSON (a non-finite one as 0: JSON has no NaN).
fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        "0".into()
    }
}

fn pose_json(p: &Pose) -> String {
    let [w, x, y, z] = p.quaternion();
    format!(
        r#"{{"position":{{"x":{},"y":{},"z":{}}},"orientation":{{"x":{},"y":{},"z":{},"w":{}}}}}"#,
        num(p.t[0]),
        num(p.t[1]),
        num(p.t[2]),
        num(x),
        num(y),
        num(z),
        num(w)
    )
}

impl FoxgloveWriter {
    /// Creates (or truncates) `path` and declares the schemas and channels.
    pub fn create(path: &Path) -> Result<Self> {
        let file = std::fs::File::create(path).map_err(|e| DataError::io(path, e))?;
        let fail = |e: mcap::McapError| DataError::Invalid(format!("{}: {e}", path.display()));
        let opts = mcap::WriteOptions::new()
            .profile("")
            .library(concat!("ulvio ", env!("CARGO_PKG_VERSION")));
        let mut mcap = opts.create(BufWriter::new(file)).map_err(fail)?;
        let none = BTreeMap::new();
        let mut channel = |name: &str, schema: &str, topic: &str| -> Result<u16> {
            let s = mcap
                .add_schema(name, "jsonschema", schema.as_bytes())
                .map_err(fail)?;
            mcap.add_channel(s, topic, "json", &none).map_err(fail)
        };
        let pose = channel("foxglove.PoseInFrame", &pose_in_frame_schema(), POSE_TOPIC)?;
        let trajectory = channel(
            "foxglove.PosesInFrame",
            &poses_in_frame_schema(),
            TRAJECTORY_TOPIC,
        )?;
        let adaptation = channel("ulvio.Adaptation", ADAPTATION_SCHEMA, ADAPTATION_TOPIC)?;
        Ok(FoxgloveWriter {
            path: path.to_path_buf(),
            mcap,
            pose,
            trajectory,
            adaptation,
            seq: 0,
            poses: Vec::new(),
        })
    }

    fn put(&mut self, channel: u16, t: f64, json: &str) -> Result<()> {
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.seq,
            log_time: nanos(t),
            publish_time: nanos(t),
        };
        self.seq = self.seq.wrapping_add(1);
        self.mcap
            .write_to_known_channel(&header, json.as_bytes())
            .map_err(|e| DataError::Invalid(format!("{}: {e}", self.path.display())))
    }

    /// Writes one frame's pose at its time `t` (s), and what the adaptation did on it.
    pub fn frame(&mut self, t: f64, pose: &Pose, adaptation: Option<Adaptation>) -> Result<()> {
        let msg = format!(
            r#"{{"timestamp":{},"frame_id":"{FRAME_ID}","pose":{}}}"#,
            time_json(t),
            pose_json(pose)
        );
        self.put(self.pose, t, &msg)?;
        if let Some(a) = adaptation {
            let msg = format!(
                r#"{{"domain":{},"loss":{},"updated":{}}}"#,
                a.domain,
                num(f64::from(a.loss)),
                a.updated
            );
            self.put(self.adaptation, t, &msg)?;
        }
        self.poses.push((t, *pose));
        Ok(())
    }

    /// Writes the whole path (at the last frame's time) and the file's summary.
    pub fn finish(mut self) -> Result<()> {
        if let Some(&(t, _)) = self.poses.last() {
            let mut msg = format!(
                r#"{{"timestamp":{},"frame_id":"{FRAME_ID}","poses":["#,
                time_json(t)
            );
            for (i, (_, p)) in self.poses.iter().enumerate() {
                if i > 0 {
                    msg.push(',');
                }
                let _ = write!(msg, "{}", pose_json(p));
            }
            msg.push_str("]}");
            self.put(self.trajectory, t, &msg)?;
        }
        let fail = |e: mcap::McapError| DataError::Invalid(format!("{}: {e}", self.path.display()));
        self.mcap.finish().map_err(fail)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vio_data::pose::rot_z;

    #[test]
    fn the_file_holds_the_schemas_and_the_messages_in_json() {
        let dir = std::env::temp_dir().join(format!("ulvio-foxglove-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("out.mcap");
        let mut w = FoxgloveWriter::create(&path).unwrap();
        let a = Pose {
            r: rot_z(0.5),
            t: [1.0, 2.0, 3.0],
        };
        w.frame(1.7e9, &Pose::IDENTITY, None).unwrap();
        let step = Adaptation {
            domain: 1,
            loss: 0.25,
            updated: true,
        };
        w.frame(1.7e9 + 0.1, &a, Some(step)).unwrap();
        w.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let mut topics: BTreeMap<String, Vec<(u64, serde_json::Value)>> = BTreeMap::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            let schema = m.channel.schema.as_ref().unwrap();
            assert_eq!(schema.encoding, "jsonschema");
            let topic = m.channel.topic.clone();
            let want = match topic.as_str() {
                POSE_TOPIC => "foxglove.PoseInFrame",
                TRAJECTORY_TOPIC => "foxglove.PosesInFrame",
                _ => "ulvio.Adaptation",
            };
            assert_eq!(schema.name, want);
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            topics.entry(topic).or_default().push((m.log_time, v));
        }
        let poses = &topics[POSE_TOPIC];
        assert_eq!(poses.len(), 2);
        assert_eq!(poses[1].0, 1_700_000_000_100_000_000);
        let p = &poses[1].1;
        assert_eq!(p["frame_id"], FRAME_ID);
        assert_eq!(p["timestamp"]["sec"], 1_700_000_000u64);
        assert_eq!(p["timestamp"]["nsec"], 100_000_000u64);
        assert_eq!(p["pose"]["position"]["z"], 3.0);
        // A turn of 0.5 rad about z: w = cos 0.25, z = sin 0.25.
        let q = &p["pose"]["orientation"];
        assert!((q["w"].as_f64().unwrap() - 0.25f64.cos()).abs() < 1e-12);
        assert!((q["z"].as_f64().unwrap() - 0.25f64.sin()).abs() < 1e-12);
        let ad = &topics[ADAPTATION_TOPIC];
        assert_eq!(ad.len(), 1);
        assert_eq!(ad[0].1["domain"], 1);
        assert_eq!(ad[0].1["updated"], true);
        let path_msgs = &topics[TRAJECTORY_TOPIC];
        assert_eq!(path_msgs.len(), 1);
        assert_eq!(path_msgs[0].1["poses"].as_array().unwrap().len(), 2);
        std::fs::remove_dir_all(&dir).ok();
    }
}
