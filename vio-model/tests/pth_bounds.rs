//! The `.pth` reader does work and builds memory linear in its input: small crafted pickles
//! that reuse one large value (a memoised argument tuple, string, size list or storage key) over
//! and over, views that expand a tiny storage, and zip entries nested inside one another. Each
//! must give the right tensors or a typed error, and the bytes the reader allocates (counted
//! per thread by the allocator below, so tests running in parallel do not mix) must stay within
//! a constant times the input plus the documented output budget. Before the fix these inputs
//! allocated gigabytes: each reuse copied the value.

#![cfg(feature = "pth")]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use vio_model::pth::{read_pth_bytes, PthData, PthError, PthTensor};

mod pth_writer;
use pth_writer::*;

// ---------------------------------------------------------------------------------------------
// Per-thread allocation accounting.

struct PerThread;

thread_local! {
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
    static TOTAL: Cell<usize> = const { Cell::new(0) };
}

fn on_alloc(n: usize) {
    let _ = LIVE.try_with(|l| {
        let v = l.get() + n as isize;
        l.set(v);
        let _ = PEAK.try_with(|p| p.set(p.get().max(v)));
    });
    let _ = TOTAL.try_with(|t| t.set(t.get() + n));
}

fn on_free(n: usize) {
    let _ = LIVE.try_with(|l| l.set(l.get() - n as isize));
}

// SAFETY: forwards every call to `System` unchanged; only counts, in thread-locals that need
// no allocation (const-initialised `Cell`s without destructors).
unsafe impl GlobalAlloc for PerThread {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        on_alloc(l.size());
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        on_free(l.size());
        System.dealloc(p, l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        on_free(l.size());
        on_alloc(n);
        System.realloc(p, l, n)
    }
}

#[global_allocator]
static A: PerThread = PerThread;

/// What reading `z` allocated on this thread: (peak live bytes above the start, total bytes).
fn read_counted(z: &[u8]) -> (Result<Vec<PthTensor>, PthError>, usize, usize) {
    let start = LIVE.with(Cell::get);
    PEAK.with(|p| p.set(start));
    TOTAL.with(|t| t.set(0));
    let r = read_pth_bytes(z, "crafted.pth");
    let peak = (PEAK.with(Cell::get) - start) as usize;
    (r, peak, TOTAL.with(Cell::get))
}

/// The bound every crafted input must meet, for peak and total alike: 64 bytes per
/// input byte (the pickle machine's values, interned strings, memo and stack, each grown by
/// doubling) plus the output budget (four times the file and 1 MiB).
fn bound(input: usize) -> usize {
    64 * input + 4 * input + (1 << 20) + (1 << 20)
}

fn check_bounded(what: &str, z: &[u8]) -> Result<Vec<PthTensor>, PthError> {
    let (r, peak, total) = read_counted(z);
    println!(
        "{what}: {} input bytes, peak {peak} B, total {total} B allocated",
        z.len()
    );
    assert!(peak <= bound(z.len()), "{what}: peak {peak} B");
    assert!(
        total <= bound(z.len()),
        "{what}: allocated {total} B in all"
    );
    r
}

fn memo(p: Pickle, slot: u8) -> Pickle {
    p.op(&[b'q', slot])
}

fn get(p: Pickle, slot: u8) -> Pickle {
    p.op(&[b'h', slot])
}

/// `('storage', torch.<ty>, key, 'cpu', 10)` loaded as a storage.
fn storage(p: Pickle, ty: &str, key: &str) -> Pickle {
    p.op(b"(")
        .str("storage")
        .global("torch", ty)
        .str(key)
        .str("cpu")
        .int(10)
        .op(b"tQ")
}

fn floats_archive(pkl: &[u8]) -> Vec<u8> {
    zip(&[
        ("archive/data.pkl", pkl, 0),
        ("archive/data/0", &ten_floats(), 0),
    ])
}

// ---------------------------------------------------------------------------------------------

#[test]
fn a_memoised_argument_tuple_is_not_copied_per_call() {
    // args = (storage, 0, (), (), None x 20000), then 20000 x `_rebuild_tensor_v2(*args)`.
    let mut p = Pickle::default().op(b"\x80\x02");
    p = memo(p.global("torch._utils", "_rebuild_tensor_v2"), 0);
    p = storage(p.op(b"("), "FloatStorage", "0").int(0).op(b"))");
    p = p.op(&[b'N'; 20_000]).op(b"t");
    p = memo(p, 1);
    p = p.op(b"0");
    for _ in 0..20_000 {
        p = get(get(p, 0), 1).op(b"R0");
    }
    let p = get(get(p.ordered_dict().op(b"(").str("x"), 0), 1).op(b"Ru.");
    let got = check_bounded("argument tuple", &floats_archive(&p.0)).unwrap();
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].shape, Vec::<usize>::new());
    assert_eq!(got[0].data, PthData::F32(vec![0.0]));
}

#[test]
fn a_memoised_string_is_not_copied_per_global_key_or_call() {
    let big = "m".repeat(100_000);
    let mut p = memo(
        memo(Pickle::default().op(b"\x80\x02").str(&big), 0).str("n"),
        1,
    );
    // 3000 global lookups, 3000 calls of that global, 3000 dict items under the same key.
    for _ in 0..3000 {
        p = get(get(p, 0), 1).op(b"\x930");
    }
    for _ in 0..3000 {
        p = get(get(p, 0), 1).op(b"\x93)R0");
    }
    p = p.op(b"}");
    for _ in 0..3000 {
        p = get(p, 0).op(b"Ns");
    }
    let p = p.op(b".");
    let e = check_bounded("strings", &floats_archive(&p.0)).unwrap_err();
    assert!(
        matches!(&e, PthError::NoStateDict { what, .. } if what == "no dict of tensors in the checkpoint"),
        "{e}"
    );
}

#[test]
fn a_long_storage_key_is_looked_up_once() {
    // 4000 empty tensors of one storage whose key is 60000 bytes long.
    let key = "k".repeat(60_000);
    let mut p = Pickle::default().op(b"\x80\x02");
    p = memo(p.global("torch._utils", "_rebuild_tensor_v2"), 0);
    p = storage(p.op(b"("), "FloatStorage", &key)
        .int(0)
        .ints(&[0])
        .ints(&[1])
        .op(b"t");
    p = memo(p, 1).op(b"0").ordered_dict().op(b"(");
    for i in 0..4000 {
        p = get(get(p.str(&format!("t{i}")), 0), 1).op(b"R");
    }
    let p = p.op(b"u.");
    let record = format!("archive/data/{key}");
    let z = zip(&[("archive/data.pkl", &p.0, 0), (&record, &ten_floats(), 0)]);
    let got = check_bounded("storage key", &z).unwrap();
    assert_eq!(got.len(), 4000);
    for (i, t) in got.iter().enumerate() {
        assert_eq!(t.name, format!("t{i}"));
        assert_eq!(t.shape, [0]);
        assert!(t.data.is_empty());
    }
}

#[test]
fn a_memoised_size_list_is_not_copied_per_tensor_and_is_bounded() {
    // size = stride = (1,) * 20000, then 2000 tensors of it, then one in the state_dict.
    let mut p = Pickle::default().op(b"\x80\x02");
    p = memo(p.global("torch._utils", "_rebuild_tensor_v2"), 0);
    p = storage(p.op(b"("), "FloatStorage", "0").int(0).op(b"(");
    for _ in 0..20_000 {
        p = p.op(b"K\x01");
    }
    p = memo(p.op(b"t"), 2);
    p = memo(get(p, 2).op(b"t"), 1).op(b"0");
    for _ in 0..2000 {
        p = get(get(p, 0), 1).op(b"R0");
    }
    let p = get(get(p.ordered_dict().op(b"(").str("x"), 0), 1).op(b"Ru.");
    let e = check_bounded("size list", &floats_archive(&p.0)).unwrap_err();
    assert_eq!(
        e.to_string(),
        "crafted.pth: tensor `x`: size has 20000 dimensions, more than 64"
    );
}

#[test]
fn a_dict_shared_by_every_item_is_searched_once() {
    // d = {k0: None, ..., k4999: None}; root = {j0: d, ..., j4999: d}: no tensors anywhere.
    let mut p = Pickle::default().op(b"\x80\x02}");
    p = memo(p, 0).op(b"(");
    for i in 0..5000 {
        p = p.str(&format!("k{i}")).op(b"N");
    }
    p = p.op(b"u0}(");
    for i in 0..5000 {
        p = get(p.str(&format!("j{i}")), 0);
    }
    let p = p.op(b"u.");
    let e = check_bounded("shared dict", &floats_archive(&p.0)).unwrap_err();
    assert!(
        matches!(&e, PthError::NoStateDict { what, .. } if what == "no dict of tensors in the checkpoint"),
        "{e}"
    );
}

fn stride0(ty: &str, key: &str, n: i64) -> Pickle {
    Pickle::default().tensor(ty, key, 10, 0, &[n], &[0])
}

#[test]
fn a_stride_0_view_is_held_to_the_budget() {
    // A 2^28-element view of one byte: 256 MiB as u8, 1 GiB once widened to f32 by the model.
    let pkl = state_dict(vec![("x", stride0("ByteStorage", "0", 1 << 28))]);
    let z = zip(&[
        ("archive/data.pkl", &pkl, 0),
        ("archive/data/0", &[7u8; 10], 0),
    ]);
    assert!(z.len() < 500, "{} bytes", z.len());
    let e = check_bounded("stride 0, one", &z).unwrap_err();
    let m = e.to_string();
    assert!(
        m.starts_with("crafted.pth: tensor `x`: its 268435456 elements") && m.ends_with("expand"),
        "{m}"
    );

    // Views within the budget one by one are refused once together they pass it: 512 KiB each.
    let items = (0..8)
        .map(|i| (format!("t{i}"), stride0("FloatStorage", "0", 1 << 17)))
        .collect::<Vec<_>>();
    let pkl = state_dict(
        items
            .iter()
            .map(|(n, p)| (n.as_str(), Pickle(p.0.clone())))
            .collect(),
    );
    let e = check_bounded("stride 0, several", &floats_archive(&pkl)).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("crafted.pth: tensor `t2`: its 131072 elements"),
        "{e}"
    );

    // And one small view is fine, with the right values.
    let pkl = state_dict(vec![("x", stride0("FloatStorage", "0", 1000))]);
    let got = check_bounded("stride 0, small", &floats_archive(&pkl)).unwrap();
    assert_eq!(got[0].data, PthData::F32(vec![0.0; 1000]));
}

/// An archive whose storage entries are nested: entry `j`'s local header sits inside entry
/// `j-1`'s data, and every entry's data runs to the end of one shared tail, so checking each
/// CRC would read the tail once per entry.
fn nested_archive(k: usize, tail: usize) -> Vec<u8> {
    let items: Vec<(String, Pickle)> = (0..k)
        .map(|j| {
            let t = Pickle::default().tensor("FloatStorage", &j.to_string(), 0, 0, &[0], &[1]);
            (format!("t{j}"), t)
        })
        .collect();
    let pkl = state_dict(
        items
            .iter()
            .map(|(n, p)| (n.as_str(), Pickle(p.0.clone())))
            .collect(),
    );
    let local = |name: &str, out: &mut Vec<u8>| {
        out.extend(0x0403_4b50u32.to_le_bytes());
        out.extend(20u16.to_le_bytes());
        out.extend([0u8; 20]); // flags, method, time, date, CRC and sizes: the reader uses the
                               // central directory's
        out.extend((name.len() as u16).to_le_bytes());
        out.extend(0u16.to_le_bytes());
        out.extend(name.as_bytes());
    };
    let mut out = Vec::new();
    local("archive/data.pkl", &mut out);
    let pkl_at = (0, out.len());
    out.extend(&pkl);
    let mut entries = vec![(
        "archive/data.pkl".to_string(),
        pkl_at.0,
        pkl_at.1,
        pkl.len(),
    )];
    for j in 0..k {
        let name = format!("archive/data/{j}");
        let at = out.len();
        local(&name, &mut out);
        entries.push((name, at, out.len(), 0));
    }
    out.extend(vec![0u8; tail]);
    let end = out.len();
    let mut central = Vec::new();
    for (name, at, data, len) in &entries {
        let len = if *len == 0 { end - data } else { *len };
        let crc = crc32(&out[*data..*data + len]);
        central.extend(0x0201_4b50u32.to_le_bytes());
        central.extend([20, 0, 20, 0, 0, 0, 0, 0, 0, 0, 0, 0]); // versions, flags, method, time
        central.extend(crc.to_le_bytes());
        central.extend((len as u32).to_le_bytes());
        central.extend((len as u32).to_le_bytes());
        central.extend((name.len() as u16).to_le_bytes());
        central.extend([0u8; 12]); // extra, comment, disk, attributes
        central.extend((*at as u32).to_le_bytes());
        central.extend(name.as_bytes());
    }
    let cd_at = out.len();
    out.extend(&central);
    out.extend(0x0605_4b50u32.to_le_bytes());
    out.extend([0u8; 4]);
    out.extend((entries.len() as u16).to_le_bytes());
    out.extend((entries.len() as u16).to_le_bytes());
    out.extend((central.len() as u32).to_le_bytes());
    out.extend((cd_at as u32).to_le_bytes());
    out.extend(0u16.to_le_bytes());
    out
}

#[test]
fn nested_zip_entries_are_refused_not_hashed_over_and_over() {
    // One entry alone is fine: the tail is its data.
    let got = read_pth_bytes(&nested_archive(1, 1000), "n.pth").unwrap();
    assert_eq!(got.len(), 1);
    // 200 nested entries over a 64 KiB tail would hash 13 MB for a 75 KB file.
    let z = nested_archive(200, 64 << 10);
    let e = check_bounded("nested entries", &z).unwrap_err();
    let m = e.to_string();
    assert!(m.contains("entries overlap"), "{m}");
}
