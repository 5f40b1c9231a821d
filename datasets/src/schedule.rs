//! Corruption schedules (spec section 5): which corruption, if any, a test sequence sees at each
//! frame, and the matching ground-truth domain for the adaptation's domain-discriminative
//! feature (ddf) accuracy.

use crate::corrupt::{Corruption, Kind};
use crate::error::{DataError, Result};
use std::str::FromStr;

/// A corruption schedule, as data.
#[derive(Clone, Debug, PartialEq)]
pub enum Schedule {
    /// No corruption at all.
    Clean,
    /// One corruption throughout.
    Stationary(Corruption),
    /// Clean, then `corruption` for times in `[t0, t1)` seconds, then clean again (the paper:
    /// blur on KITTI 07 from 22 s to 88 s).
    SingleShift {
        /// The corruption while the shift is on.
        corruption: Corruption,
        /// Start of the corrupted span, in seconds (inclusive).
        t0: f64,
        /// End of the corrupted span, in seconds (exclusive).
        t1: f64,
    },
    /// `kinds` in turn, `segment` frames each, cycling (the paper: blur, rain, snow, contrast).
    Continual {
        /// The corruptions in the order they take turns; empty means clean.
        kinds: Vec<Corruption>,
        /// Frames each corruption lasts; 0 means clean.
        segment: usize,
    },
}

impl Schedule {
    /// The corruption active at `frame` (0-based) and `time` (seconds); `None` is clean.
    pub fn at(&self, frame: usize, time: f64) -> Option<&Corruption> {
        self.active(frame, time).map(|(_, c)| c)
    }

    /// The domain at `frame` and `time`: 0 clean, `k` for the k-th kind (1-based; always 1
    /// for stationary and single-shift schedules).
    pub fn domain(&self, frame: usize, time: f64) -> usize {
        self.active(frame, time).map_or(0, |(i, _)| i + 1)
    }

    /// The active corruption with its 0-based index among the schedule's kinds.
    fn active(&self, frame: usize, time: f64) -> Option<(usize, &Corruption)> {
        match self {
            Schedule::Clean => None,
            Schedule::Stationary(c) => Some((0, c)),
            Schedule::SingleShift { corruption, t0, t1 } => {
                (*t0 <= time && time < *t1).then_some((0, corruption))
            }
            Schedule::Continual { kinds, segment } => {
                // Checked: the fields are public, so an empty list or a zero segment must not
                // divide by zero; such a schedule is clean.
                let i = frame.checked_div(*segment)?.checked_rem(kinds.len())?;
                Some((i, &kinds[i]))
            }
        }
    }

    /// Parses the short form, every random corruption drawing from `seed` (and, if `fixed`,
    /// keeping its random layer across frames):
    ///
    /// ```text
    /// clean
    /// stationary:KIND:SEVERITY                  e.g. stationary:blur:3
    /// shift:KIND:SEVERITY:T0:T1                 e.g. shift:blur:3:22:88   (seconds, T0 < T1)
    /// continual:KIND,KIND,...:SEVERITY:SEGMENT  e.g. continual:blur,rain,snow,contrast:3:200
    /// ```
    ///
    /// KIND is a [`Kind`] name (`multiplicative, blur, rain, snow, shadow, brightness,
    /// contrast, defocus, motion`), SEVERITY 1..=5, SEGMENT the frames per kind (at least 1).
    /// Errors quote the whole string and name the bad part.
    pub fn parse(s: &str, seed: u64, fixed: bool) -> Result<Schedule> {
        let bad = |msg: String| DataError::Invalid(format!("schedule '{s}': {msg}"));
        let parts: Vec<&str> = s.trim().split(':').map(str::trim).collect();
        let arity = |n: usize, form: &str| {
            if parts.len() == n {
                Ok(())
            } else {
                Err(bad(format!("expected {form}")))
            }
        };
        let corruption = |kind: &str, severity: &str| -> Result<Corruption> {
            let kind: Kind = kind.parse().map_err(|e: DataError| bad(e.to_string()))?;
            let severity: u8 = severity
                .parse()
                .map_err(|_| bad(format!("severity '{severity}' is not a number 1..=5")))?;
            Corruption::new(kind, severity, seed, fixed).map_err(|e| bad(e.to_string()))
        };
        match parts[0] {
            "clean" => arity(1, "clean").map(|()| Schedule::Clean),
            "stationary" => {
                arity(3, "stationary:KIND:SEVERITY")?;
                Ok(Schedule::Stationary(corruption(parts[1], parts[2])?))
            }
            "shift" => {
                arity(5, "shift:KIND:SEVERITY:T0:T1")?;
                let c = corruption(parts[1], parts[2])?;
                let time = |name: &str, v: &str| -> Result<f64> {
                    v.parse::<f64>()
                        .ok()
                        .filter(|t| t.is_finite())
                        .ok_or_else(|| bad(format!("{name} '{v}' is not a time in seconds")))
                };
                let (t0, t1) = (time("T0", parts[3])?, time("T1", parts[4])?);
                if t0 >= t1 {
                    return Err(bad(format!("T0 {t0} is not before T1 {t1}")));
                }
                Ok(Schedule::SingleShift {
                    corruption: c,
                    t0,
                    t1,
                })
            }
            "continual" => {
                arity(4, "continual:KIND,KIND,...:SEVERITY:SEGMENT")?;
                let kinds = parts[1]
                    .split(',')
                    .map(|k| corruption(k.trim(), parts[2]))
                    .collect::<Result<Vec<_>>>()?;
                let segment = parts[3]
                    .parse::<usize>()
                    .ok()
                    .filter(|&n| n > 0)
                    .ok_or_else(|| {
                        bad(format!(
                            "segment '{}' is not a positive number of frames",
                            parts[3]
                        ))
                    })?;
                Ok(Schedule::Continual { kinds, segment })
            }
            other => Err(bad(format!(
                "unknown schedule '{other}' (clean, stationary, shift or continual)"
            ))),
        }
    }
}

impl FromStr for Schedule {
    type Err = DataError;

    /// [`Schedule::parse`] with seed 0, random layers drawn afresh each frame.
    fn from_str(s: &str) -> Result<Schedule> {
        Schedule::parse(s, 0, false)
    }
}

/// Frames from another provider, corrupted as a [`Schedule`] says for each frame's index and
/// time: the camera of the adaptation experiments.
pub struct ScheduledFrames {
    /// The provider of the uncorrupted frames.
    pub inner: Box<dyn crate::kitti::FrameProvider + Send>,
    /// Which corruption each frame gets, by its index and its time in `times`.
    pub schedule: Schedule,
    /// Frame times in seconds (the schedule's clock); frame `i` at `times[i]`.
    pub times: Vec<f64>,
}

impl ScheduledFrames {
    /// A sequence's frames with `schedule` applied on the sequence's own clock (its frame
    /// times, else the frame index); a clean schedule leaves them as they are.
    pub fn apply(
        (seq, frames): crate::kitti::SequenceWithFrames,
        schedule: Schedule,
    ) -> crate::kitti::SequenceWithFrames {
        if schedule == Schedule::Clean {
            return (seq, frames);
        }
        let times = seq.times().map_or_else(Vec::new, <[f64]>::to_vec);
        let inner = ScheduledFrames {
            inner: frames,
            schedule,
            times,
        };
        (seq, Box::new(inner))
    }
}

impl crate::kitti::FrameProvider for ScheduledFrames {
    fn frame(&mut self, i: usize) -> Result<crate::image::Image> {
        let img = self.inner.frame(i)?;
        let t = self.times.get(i).copied().unwrap_or(i as f64);
        match self.schedule.at(i, t) {
            Some(c) => c.apply(&img, i as u64),
            None => Ok(img),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(kind: Kind, severity: u8) -> Corruption {
        Corruption::new(kind, severity, 0, false).unwrap()
    }

    #[test]
    fn clean_and_stationary() {
        let s = Schedule::Clean;
        assert_eq!((s.at(0, 0.0), s.domain(5, 1.0)), (None, 0));
        let s = Schedule::Stationary(c(Kind::Rain, 2));
        assert_eq!(
            (s.at(999, 99.9), s.domain(0, 0.0)),
            (Some(&c(Kind::Rain, 2)), 1)
        );
    }

    #[test]
    fn single_shift_is_half_open_in_time() {
        // Blur from 22 s to 88 s; at KITTI's 10 Hz, frame 300 is 30 s. The frame index does
        // not matter, only the time.
        let s = Schedule::SingleShift {
            corruption: c(Kind::GaussianBlur, 3),
            t0: 22.0,
            t1: 88.0,
        };
        for (t, dom) in [
            (0.0, 0),
            (21.99, 0),
            (22.0, 1),
            (30.0, 1),
            (87.99, 1),
            (88.0, 0),
            (1e3, 0),
        ] {
            assert_eq!(s.domain(300, t), dom, "t = {t}");
            assert_eq!(s.at(300, t).is_some(), dom == 1, "t = {t}");
        }
    }

    #[test]
    fn continual_cycles_in_order() {
        let kinds = [Kind::GaussianBlur, Kind::Rain, Kind::Snow, Kind::Contrast];
        let s = Schedule::Continual {
            kinds: kinds.iter().map(|&k| c(k, 3)).collect(),
            segment: 200,
        };
        // frame / 200 mod 4: 0 -> blur, 199 -> blur, 200 -> rain, 799 -> contrast,
        // 800 -> blur again, 1234 -> 6 mod 4 = 2 -> snow.
        for (frame, dom) in [(0, 1), (199, 1), (200, 2), (799, 4), (800, 1), (1234, 3)] {
            assert_eq!(s.domain(frame, 0.0), dom, "frame {frame}");
            assert_eq!(
                s.at(frame, 0.0).unwrap().kind,
                kinds[dom - 1],
                "frame {frame}"
            );
        }
        // Degenerate public fields: clean, not a division by zero.
        let z = Schedule::Continual {
            kinds: vec![c(Kind::Rain, 1)],
            segment: 0,
        };
        assert_eq!(z.domain(10, 0.0), 0);
        let e = Schedule::Continual {
            kinds: vec![],
            segment: 5,
        };
        assert_eq!(e.at(10, 0.0), None);
    }

    #[test]
    fn parses_the_short_forms() {
        assert_eq!("clean".parse::<Schedule>().unwrap(), Schedule::Clean);
        assert_eq!(
            "stationary:blur:3".parse::<Schedule>().unwrap(),
            Schedule::Stationary(c(Kind::GaussianBlur, 3))
        );
        assert_eq!(
            " shift:blur:3:22:88 ".parse::<Schedule>().unwrap(),
            Schedule::SingleShift {
                corruption: c(Kind::GaussianBlur, 3),
                t0: 22.0,
                t1: 88.0
            }
        );
        assert_eq!(
            "continual:blur,rain,snow,contrast:3:200"
                .parse::<Schedule>()
                .unwrap(),
            Schedule::Continual {
                kinds: [Kind::GaussianBlur, Kind::Rain, Kind::Snow, Kind::Contrast]
                    .map(|k| c(k, 3))
                    .to_vec(),
                segment: 200
            }
        );
        // Seed and fixed reach every corruption.
        let s = Schedule::parse("continual:rain,motion:2:10", 42, true).unwrap();
        let want = |k| Corruption::new(k, 2, 42, true).unwrap();
        assert_eq!(
            s,
            Schedule::Continual {
                kinds: vec![want(Kind::Rain), want(Kind::MotionBlur)],
                segment: 10
            }
        );
    }

    #[test]
    fn parse_errors_name_the_bad_part() {
        for (s, part) in [
            ("", "unknown schedule ''"),
            ("sunny", "unknown schedule 'sunny'"),
            ("clean:blur", "expected clean"),
            ("stationary:blur", "expected stationary:KIND:SEVERITY"),
            ("stationary:blur:3:4", "expected stationary:KIND:SEVERITY"),
            ("stationary:fog:3", "'fog'"),
            ("stationary:blur:x", "severity 'x'"),
            ("stationary:blur:6", "severity 6"),
            ("shift:blur:3:22", "expected shift:KIND:SEVERITY:T0:T1"),
            ("shift:blur:3:soon:88", "T0 'soon'"),
            ("shift:blur:3:22:inf", "T1 'inf'"),
            ("shift:blur:3:88:22", "T0 88 is not before T1 22"),
            ("continual:blur,,rain:3:200", "unknown corruption kind ''"),
            ("continual:blur,rain:0:200", "severity 0"),
            ("continual:blur,rain:3:0", "segment '0'"),
            ("continual:blur,rain:3:-5", "segment '-5'"),
        ] {
            let e = s.parse::<Schedule>().unwrap_err().to_string();
            assert!(
                e.contains(&format!("schedule '{s}'")) && e.contains(part),
                "{s}: {e}"
            );
        }
    }
}
