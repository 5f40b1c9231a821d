//! `ulvio run` on broken input: a KITTI IMU with non-finite rows, and a recording whose IMU
//! stops for longer than two frame intervals. Each is an error naming the file or topic and
//! time, with exit code 1, never NaN poses.

mod common;
use common::*;
use datasets::bag::{BagWrite, ImageCodec, McapCompression, McapWriter};
use datasets::image::Image;
use datasets::mat::{read_mat, write_mat, MatArray};
use vio_data::ImuSample;

#[test]
fn a_kitti_imu_with_nan_rows_is_an_error_naming_the_file_and_row() {
    let root = tmp("kitti");
    let r = root.to_str().unwrap();
    let (code, _, err) = ulvio(&[
        "synth",
        "--drive",
        "procedural:1",
        "--frames",
        "12",
        "--out",
        r,
    ]);
    assert_eq!(code, 0, "{err}");
    let seq = std::fs::read_dir(root.join("sequences"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .file_name()
        .into_string()
        .unwrap();
    let mat = root.join("imus").join(format!("{seq}.mat"));
    let arrays = read_mat(&mat).unwrap();
    let mut rows: Vec<[f64; 6]> = arrays[0].to_rows::<6>().unwrap();
    for row in &mut rows[40..50] {
        row[2] = f64::NAN;
    }
    write_mat(&mat, &[MatArray::from_rows(&arrays[0].name, &rows)]).unwrap();
    let out = tmp("nan.txt");
    let (code, _, err) = ulvio(&[
        "run",
        "--data",
        r,
        "--seq",
        &seq,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains(mat.to_str().unwrap()) && err.contains("IMU row 40"),
        "{err}"
    );
}

#[test]
fn an_imu_gap_longer_than_two_frame_intervals_is_an_error_naming_topic_and_time() {
    let bag = tmp("gap.mcap");
    let mut w = Box::new(McapWriter::create(&bag, McapCompression::None).unwrap());
    let frame = Image {
        width: 64,
        height: 32,
        channels: 3,
        data: (0..64 * 32 * 3).map(|i| (i % 251) as u8).collect(),
    };
    let t0 = 1.7e9;
    for k in 0..=300 {
        // 100 Hz, with nothing from 1.0 to 1.5 s.
        let t = t0 + k as f64 * 0.01;
        if (101..150).contains(&k) {
            continue;
        }
        let s = ImuSample::from_parts(t, [0.0, 0.0, 9.81], [0.0; 3]);
        w.write_imu("/imu0", &s, "imu").unwrap();
        if k % 10 == 0 {
            w.write_image("/cam0", t, &frame, ImageCodec::Rgb8, "cam")
                .unwrap();
        }
    }
    w.finish().unwrap();
    let out = tmp("gap.tum");
    let (code, _, err) = ulvio(&[
        "run",
        "--data",
        bag.to_str().unwrap(),
        "--format",
        "tum",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("/imu0") && err.contains("no IMU sample from 1700000001.0"),
        "{err}"
    );
}
