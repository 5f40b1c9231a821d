//! Writes the synthetic seed corpus of the cargo-fuzz targets (`fuzz/`): small valid files of
//! each format made with the project's own writers, plus a few hand-written text files. Nothing
//! is derived from the KITTI data under `../shared` (non-commercial), so the corpus can be
//! committed.
//!
//! `cargo run --release -p ulvio-cli --example fuzz_seeds -- fuzz/corpus`

use std::path::{Path, PathBuf};
use tensor::Tensor;
use vio_model::weights::{to_safetensors_bytes, Checkpoint, StoreAs, Value};

#[path = "../../vio-model/tests/pth_writer/mod.rs"]
mod pth_writer;
use pth_writer::{state_dict, zip, Pickle};

type Error = Box<dyn std::error::Error>;

fn put(root: &Path, target: &str, name: &str, bytes: &[u8]) -> Result<(), Error> {
    let d = root.join(target);
    std::fs::create_dir_all(&d)?;
    std::fs::write(d.join(name), bytes)?;
    Ok(())
}

fn safetensors(root: &Path) -> Result<(), Error> {
    let mut ck = Checkpoint::default();
    let w = Tensor::from_vec([2, 3], vec![0.5, -1.0, 2.0, 0.0, 1e-3, 7.0])?;
    ck.tensors
        .push(("visual_encoder.conv1.conv.weight".into(), Value::F32(w)));
    ck.tensors.push((
        "visual_encoder.conv1.norm.num_batches_tracked".into(),
        Value::I64 {
            shape: vec![],
            data: vec![12],
        },
    ));
    ck.metadata.insert("source".into(), "fuzz seed".into());
    put(
        root,
        "safetensors",
        "tiny-f32",
        &to_safetensors_bytes(&ck, StoreAs::F32)?,
    )?;
    put(
        root,
        "safetensors",
        "tiny-f16",
        &to_safetensors_bytes(&ck, StoreAs::F16)?,
    )?;
    Ok(())
}

fn pth(root: &Path) -> Result<(), Error> {
    let pkl = state_dict(vec![
        (
            "a.weight",
            Pickle::default().tensor("FloatStorage", "0", 6, 0, &[2, 3], &[3, 1]),
        ),
        (
            "a.view",
            Pickle::default().tensor("FloatStorage", "0", 6, 1, &[2, 2], &[1, 2]),
        ),
        (
            "a.num_batches_tracked",
            Pickle::default().tensor("LongStorage", "1", 1, 0, &[], &[]),
        ),
        (
            "a.half",
            Pickle::default().tensor("HalfStorage", "2", 2, 0, &[2], &[1]),
        ),
    ]);
    let floats: Vec<u8> = [0.5f32, -1.0, 2.0, 0.0, 1e-3, 7.0]
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    let z = zip(&[
        ("archive/data.pkl", &pkl, 0),
        ("archive/byteorder", b"little", 0),
        ("archive/data/0", &floats, 0),
        ("archive/data/1", &12i64.to_le_bytes(), 0),
        ("archive/data/2", &[0x00, 0x3c, 0x00, 0xc0], 0),
        ("archive/version", b"3\n", 0),
    ]);
    assert_eq!(vio_model::pth::read_pth_bytes(&z, "tiny.pth")?.len(), 4);
    put(root, "pth", "tiny", &z)
}

fn mat(root: &Path, tmp: &Path) -> Result<(), Error> {
    use datasets::mat::{write_mat, MatArray};
    let rows: Vec<[f64; 6]> = (0..21)
        .map(|i| {
            let t = i as f64 * 0.01;
            [t.sin(), t.cos(), 0.1 * t, 9.81, -0.2 * t, 0.05]
        })
        .collect();
    let file = tmp.join("imu.mat");
    write_mat(
        &file,
        &[
            MatArray::from_rows("imu_data_interp", &rows),
            MatArray::from_rows("other", &[[1.0, 2.0]]),
        ],
    )?;
    let plain = std::fs::read(&file)?;
    put(root, "mat", "imu", &plain)?;
    // The same variables each in an miCOMPRESSED element of its own, as MATLAB writes (-v7).
    const HEADER: usize = 128;
    let mut packed = plain[..HEADER].to_vec();
    let mut at = HEADER;
    while at < plain.len() {
        let size = u32::from_le_bytes(plain[at + 4..at + 8].try_into()?) as usize;
        let end = at + 8 + size.div_ceil(8) * 8;
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
        std::io::Write::write_all(&mut z, &plain[at..end])?;
        let z = z.finish()?;
        packed.extend(15u32.to_le_bytes());
        packed.extend((z.len() as u32).to_le_bytes());
        packed.extend(&z);
        at = end;
    }
    for f in [&plain, &packed] {
        let arrays = datasets::mat::parse_mat(f, &file)?;
        assert_eq!(arrays[0].to_rows::<6>().as_deref(), Some(&rows[..]));
    }
    put(root, "mat", "imu-compressed", &packed)
}

fn png(root: &Path, tmp: &Path) -> Result<(), Error> {
    use datasets::image::{write_png, Image};
    for (name, w, h, c) in [("rgb-8x6", 8, 6, 3), ("grey-5x4", 5, 4, 1)] {
        let mut img = Image::new(w, h, c);
        for (i, v) in img.data.iter_mut().enumerate() {
            *v = (i * 37 % 256) as u8;
        }
        let file = tmp.join(format!("{name}.png"));
        write_png(&file, &img)?;
        put(root, "png", name, &std::fs::read(&file)?)?;
    }
    Ok(())
}

fn text(root: &Path) -> Result<(), Error> {
    let poses = "1 0 0 0 0 1 0 0 0 0 1 0\n\
                 9.99e-01 1.0e-03 -2.0e-03 1.5e-01 -1.0e-03 1 0 -2.0e-02 2.0e-03 0 9.99e-01 1.2\n";
    put(root, "kitti_text", "poses", poses.as_bytes())?;
    put(
        root,
        "kitti_text",
        "times",
        b"0.000000e+00\n1.036000e-01\n2.072000e-01\n",
    )?;
    let calib = "P0: 700 0 600 0 0 700 180 0 0 0 1 0\n\
                 P1: 700 0 600 -380 0 700 180 0 0 0 1 0\n\
                 P2: 700 0 600 45 0 700 180 0.2 0 0 1 0.003\n\
                 P3: 700 0 600 -330 0 700 180 1.5 0 0 1 0.003\n\
                 Tr: 0 -1 0 0 0 0 -1 -0.08 1 0 0 -0.27\n";
    put(root, "kitti_text", "calib", calib.as_bytes())?;
    let cam = "#timestamp [ns],filename\n1403715273262142976,1403715273262142976.png\n\
               1403715273312143104,1403715273312143104.png\n";
    put(root, "euroc_csv", "cam", cam.as_bytes())?;
    let imu = "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y,w_RS_S_z,a_RS_S_x [m s^-2],a_RS_S_y,a_RS_S_z\n\
               1403715273262142976,-0.099134701513277898,0.14730578886832138,0.02722713633111154,8.1476917083333333,-0.37592158333333331,-2.4026292499999999\n\
               1403715273267142912,-0.099134701513277898,0.13961605406474856,0.029321531433504733,8.033280791666666,-0.40861041666666664,-2.4026292499999999\n";
    put(root, "euroc_csv", "imu", imu.as_bytes())?;
    let gt = "#timestamp, p_x, p_y, p_z, q_w, q_x, q_y, q_z\n\
              1403715273262142976,4.688319,-1.786938,0.783338,0.534108,-0.153029,-0.827383,-0.082152\n\
              1403715273267142912,4.688177,-1.786770,0.787350,0.534640,-0.152990,-0.826976,-0.082863\n";
    put(root, "euroc_csv", "groundtruth", gt.as_bytes())?;
    let yaml = "sensor_type: camera\nT_BS:\n  cols: 4\n  rows: 4\n  data: [1.0, 0.0, 0.0, 0.1,\n         0.0, 1.0, 0.0, 0.0,\n         0.0, 0.0, 1.0, 0.0,\n         0.0, 0.0, 0.0, 1.0]\n";
    put(root, "euroc_csv", "sensor-yaml", yaml.as_bytes())?;
    Ok(())
}

fn dictionary(root: &Path, tmp: &Path) -> Result<(), Error> {
    use vio_tta::{BnDictionary, Domains, Origin, Proxy, DDF_LEN};
    // The model the fuzz target reads dictionaries for.
    let model = vio_model::UlVio::new(1, false);
    let mut dict = BnDictionary::new(&model);
    dict.add_source_copy();
    let mut domains = Domains::new();
    for (k, origin) in [(0, Origin::Calibrated), (1, Origin::Created)] {
        domains.push(Proxy {
            ddf: std::array::from_fn(|i| (i + k) as f32 * 0.01),
            radius: 0.5,
            origin,
            frames: 3 + k as u64,
        });
    }
    assert_eq!(DDF_LEN, domains.proxies()[0].ddf.len());
    let file = tmp.join("dict.safetensors");
    let maps = [
        vio_tta::experimental::DistanceMap::IDENTITY,
        vio_tta::experimental::DistanceMap {
            slope: 0.8,
            offset: 0.1,
        },
    ];
    vio_tta::store::write(&file, &dict, &domains, &maps)?;
    put(root, "dictionary", "two-rows", &std::fs::read(&file)?)
}

fn main() -> Result<(), Error> {
    let root = PathBuf::from(
        std::env::args()
            .nth(1)
            .ok_or("usage: fuzz_seeds CORPUS_DIR")?,
    );
    let tmp = std::env::temp_dir().join(format!("ulvio-fuzz-seeds-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    safetensors(&root)?;
    pth(&root)?;
    mat(&root, &tmp)?;
    png(&root, &tmp)?;
    text(&root)?;
    dictionary(&root, &tmp)?;
    std::fs::remove_dir_all(&tmp)?;
    println!("wrote the seeds under {}", root.display());
    Ok(())
}
