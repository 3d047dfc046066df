//! Interoperability: horizon's SVG and HPGL read by the programs people plot them with,
//! and its pen-up travel against gnuplot's hidden3d.
//!
//! - **vpype** (`vpype read FILE stat`) must see as many paths as `--stats` reports
//!   strokes, the same inked length (within 0.5 %), the same layers and page size, and
//!   its pen-up length plus the legs it does not count (from the plotter origin to the
//!   first stroke, and from one layer to the next) must be `--stats`' pen-up travel.
//! - **hp2xx** renders the HPGL and **rsvg-convert** the SVG of the same plot, on the same
//!   page at the same scale; at least 95 % of the inked pixels of each render must be
//!   inked (within one pixel) in the other.
//! - **gnuplot** (`set hidden3d`) plots the same function, grid and view; horizon's
//!   pen-up travel per millimetre inked must be at most 5 % of gnuplot's.
//!
//! The programs are real: `scripts/install-test-deps.sh` installs them (hp2xx,
//! librsvg2-bin, gnuplot-nox from Debian, vpype from PyPI; the PNG decoding below uses
//! only python3's standard library). A test whose program is missing prints `SKIP …` and
//! passes, unless the environment variable `CI` is set (to anything but ``, `0` or
//! `false`): CI installs them, so there a missing program is a failure.
//!
//! Each test works in its own directory under the system's temporary directory, removed
//! when it passes and kept (and named on standard error) when it fails.

use std::ffi::OsStr;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};

// ---------------------------------------------------------------------------------------
// Programs, skipping, directories
// ---------------------------------------------------------------------------------------

/// Is this CI (where every program must be there)?
fn in_ci() -> bool {
    match std::env::var("CI") {
        Ok(v) => !v.is_empty() && v != "0" && !v.eq_ignore_ascii_case("false"),
        Err(_) => false,
    }
}

/// The executable `name` on `PATH`.
fn which(name: &str) -> Option<PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|dir| dir.join(name))
        .find(|p| {
            std::fs::metadata(p)
                .map(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
                .unwrap_or(false)
        })
}

/// True when every program in `programs` is on `PATH`. Otherwise: outside CI, prints why
/// `test` is skipped and returns false; in CI, fails.
fn have(test: &str, programs: &[&str]) -> bool {
    let missing: Vec<&str> = programs
        .iter()
        .copied()
        .filter(|p| which(p).is_none())
        .collect();
    if missing.is_empty() {
        return true;
    }
    let msg = format!(
        "{test}: {} not found on PATH (scripts/install-test-deps.sh installs it)",
        missing.join(", ")
    );
    if in_ci() {
        panic!("{msg}; CI is set, so this is a failure, not a skip");
    }
    // Straight to the process's stderr: the test harness captures `eprintln!` of a
    // passing test, and a skip should be seen.
    let _ = writeln!(std::io::stderr(), "SKIP {msg}");
    false
}

/// A fresh directory for one test: removed when the test passes, kept when it fails.
struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Scratch {
        static NEXT: AtomicUsize = AtomicUsize::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.subsec_nanos())
            .unwrap_or(0);
        let dir = std::env::temp_dir().join(format!(
            "horizon-interop-{name}-{}-{}-{nanos}",
            std::process::id(),
            NEXT.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).expect("cannot create a temporary directory");
        Scratch(dir)
    }

    fn join(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("(files kept in {})", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// Runs `program` with `args` (no standard input) and asserts it succeeds.
fn run<S: AsRef<OsStr>>(program: &str, args: &[S]) -> Output {
    let shown = std::iter::once(program.to_string())
        .chain(args.iter().map(|a| {
            let a = a.as_ref().to_string_lossy();
            if a.contains([' ', '*', '(', ')', '\'']) {
                format!("'{a}'")
            } else {
                a.into_owned()
            }
        }))
        .collect::<Vec<_>>()
        .join(" ");
    let out = Command::new(program)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("cannot start `{shown}`: {e}"));
    assert!(
        out.status.success(),
        "`{shown}` failed ({}):\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

// ---------------------------------------------------------------------------------------
// horizon and its --stats
// ---------------------------------------------------------------------------------------

/// The plan line of `--stats`: `strokes N, inked L mm, pen-up travel T mm, pen lifts K`.
#[derive(Debug, Clone, Copy)]
struct Stats {
    strokes: usize,
    inked: f64,
    travel: f64,
    lifts: usize,
}

/// Runs horizon with `args` plus `--stats -o out` and returns its plan statistics.
fn horizon(args: &[&str], out: &Path) -> Stats {
    let mut all: Vec<&OsStr> = args.iter().map(OsStr::new).collect();
    all.extend([OsStr::new("--stats"), OsStr::new("-o"), out.as_os_str()]);
    let res = run(env!("CARGO_BIN_EXE_horizon"), &all);
    let err = String::from_utf8_lossy(&res.stderr);
    let line = err
        .lines()
        .find(|l| l.starts_with("strokes "))
        .unwrap_or_else(|| panic!("no `strokes …` line in --stats:\n{err}"));
    let field = |name: &str| -> f64 {
        let rest = &line[line
            .find(name)
            .unwrap_or_else(|| panic!("no `{name}` in `{line}`"))
            + name.len()..];
        let num: String = rest
            .trim_start()
            .chars()
            .take_while(|c| c.is_ascii_digit() || *c == '.' || *c == '-')
            .collect();
        num.parse()
            .unwrap_or_else(|_| panic!("bad `{name}` in `{line}`"))
    };
    Stats {
        strokes: field("strokes") as usize,
        inked: field("inked"),
        travel: field("pen-up travel"),
        lifts: field("pen lifts") as usize,
    }
}

/// horizon's own SVG: the page (mm) and, per layer in order, the paths' points.
struct HorizonSvg {
    page: (f64, f64),
    layers: Vec<Vec<Vec<(f64, f64)>>>,
}

/// Parses the SVG horizon writes (`<g …>` layers of `<path d="M x,y L x,y x,y…"/>`).
fn read_horizon_svg(path: &Path) -> HorizonSvg {
    let text = std::fs::read_to_string(path).expect("cannot read the SVG");
    let attr = |tag: &str, name: &str| -> String {
        let key = format!(" {name}=\"");
        let start = tag
            .find(&key)
            .unwrap_or_else(|| panic!("no {name} in {tag}"))
            + key.len();
        tag[start..start + tag[start..].find('"').unwrap()].to_string()
    };
    let root = &text[..text.find('>').unwrap()];
    let view: Vec<f64> = attr(root, "viewBox")
        .split(' ')
        .map(|v| v.parse().unwrap())
        .collect();
    let mut layers: Vec<Vec<Vec<(f64, f64)>>> = Vec::new();
    for tag in text.split('<').skip(1) {
        if tag.starts_with("g ") {
            layers.push(Vec::new());
        } else if tag.starts_with("path ") {
            let d = attr(tag, "d");
            let points = d
                .split(['M', 'L', ' '])
                .filter(|s| !s.is_empty())
                .map(|pair| {
                    let (x, y) = pair.split_once(',').expect("x,y");
                    (x.parse().unwrap(), y.parse().unwrap())
                })
                .collect();
            layers
                .last_mut()
                .expect("a path outside a layer")
                .push(points);
        }
    }
    HorizonSvg {
        page: (view[2], view[3]),
        layers,
    }
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

// ---------------------------------------------------------------------------------------
// vpype
// ---------------------------------------------------------------------------------------

/// CSS pixels (vpype's unit) per millimetre.
const PX_PER_MM: f64 = 96.0 / 25.4;

/// One block of `vpype stat`: a layer's or the totals.
#[derive(Debug, Default, Clone)]
struct VpypeBlock {
    length_mm: f64,
    pen_up_mm: f64,
    paths: usize,
}

#[derive(Debug, Default)]
struct VpypeStat {
    page_mm: (f64, f64),
    layers: Vec<(String, VpypeBlock)>,
    layer_count: usize,
    totals: VpypeBlock,
}

/// Parses `vpype stat`'s human-readable output (vpype 1.15):
///
/// ```text
/// Current page size: (793.70…, 1122.52…)
/// Layer 1
///   Length: 29091.33…
///   Pen-up length: 1521.17…
///   Path count: 135
///   …
/// Totals
///   Layer count: 1
///   Length: …
/// ```
///
/// Lengths and the page are in CSS pixels; they are returned in millimetres.
fn parse_vpype_stat(text: &str) -> VpypeStat {
    let mut st = VpypeStat::default();
    let mut in_totals = false;
    let num = |v: &str| -> f64 {
        v.trim()
            .parse()
            .unwrap_or_else(|_| panic!("not a number in vpype stat: `{v}`"))
    };
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("Current page size:") {
            let inner = rest.trim().trim_start_matches('(').trim_end_matches(')');
            let (w, h) = inner.split_once(',').expect("page size w, h");
            st.page_mm = (num(w) / PX_PER_MM, num(h) / PX_PER_MM);
        } else if let Some(name) = line.strip_prefix("Layer ") {
            st.layers
                .push((name.trim().to_string(), VpypeBlock::default()));
        } else if line.starts_with("Totals") {
            in_totals = true;
        } else if let Some((key, value)) = line.trim().split_once(": ") {
            if !line.starts_with("  ") || line.starts_with("    ") {
                continue; // properties, nested deeper
            }
            let block = if in_totals {
                &mut st.totals
            } else {
                match st.layers.last_mut() {
                    Some(l) => &mut l.1,
                    None => continue,
                }
            };
            match key {
                "Length" => block.length_mm = num(value) / PX_PER_MM,
                "Pen-up length" => block.pen_up_mm = num(value) / PX_PER_MM,
                "Path count" => block.paths = num(value) as usize,
                "Layer count" if in_totals => st.layer_count = num(value) as usize,
                _ => {}
            }
        }
    }
    assert!(in_totals, "no Totals in vpype stat:\n{text}");
    st
}

/// Relative difference of `a` from `b`.
fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

#[test]
fn vpype_reads_the_svg() {
    if !have("vpype_reads_the_svg", &["vpype"]) {
        return;
    }
    let dir = Scratch::new("vpype");
    // (name, horizon arguments, page in mm, layers)
    type Scene<'a> = (&'a str, &'a [&'a str], (f64, f64), usize);
    let scenes: [Scene; 4] = [
        ("wireframe", &["sin(x)*cos(z)"], (210.0, 297.0), 1),
        (
            "lines-x",
            &["sin(x)*cos(z)", "--lines", "x"],
            (210.0, 297.0),
            1,
        ),
        (
            "hidden-dashed",
            &["sin(x)*cos(z)", "--hidden", "dashed"],
            (210.0, 297.0),
            2,
        ),
        (
            "saddle-below-pens",
            &[
                "x^2/9-z^2/9",
                "--view",
                "35,-25",
                "--grid",
                "30x20",
                "--hidden",
                "pen",
                "--underside",
                "pen",
                "--page",
                "A5",
                "--landscape",
                "--resolution",
                "0.2",
            ],
            (210.0, 148.0),
            3,
        ),
    ];
    let mut failures = Vec::new();
    for (name, args, page, layers) in scenes {
        let svg = dir.join(&format!("{name}.svg"));
        let stats = horizon(args, &svg);
        let mine = read_horizon_svg(&svg);
        let out = run(
            "vpype",
            &[OsStr::new("read"), svg.as_os_str(), OsStr::new("stat")],
        );
        let st = parse_vpype_stat(&String::from_utf8_lossy(&out.stdout));

        // The pen-up legs vpype does not count: from the plotter's origin (bottom left)
        // to the first stroke, and from the last stroke of a layer to the first of the
        // next. vpype counts only the moves between paths within a layer.
        let mut at = (0.0, mine.page.1);
        let mut legs = 0.0;
        for layer in &mine.layers {
            if let Some(first) = layer.first() {
                legs += dist(at, first[0]);
                at = *layer.last().unwrap().last().unwrap();
            }
        }
        let vpype_travel = st.totals.pen_up_mm + legs;
        println!(
            "vpype {name}: paths {} (horizon strokes {}, lifts {}), length {:.2} mm (horizon {:.1} mm, {:+.4} %), \
             pen-up {:.2} mm + legs {:.2} mm = {:.2} mm (horizon travel {:.1} mm), layers {} {:?}, page {:.2} x {:.2} mm",
            st.totals.paths,
            stats.strokes,
            stats.lifts,
            st.totals.length_mm,
            stats.inked,
            100.0 * (st.totals.length_mm - stats.inked) / stats.inked,
            st.totals.pen_up_mm,
            legs,
            vpype_travel,
            stats.travel,
            st.layer_count,
            st.layers.iter().map(|(n, b)| (n.as_str(), b.paths)).collect::<Vec<_>>(),
            st.page_mm.0,
            st.page_mm.1,
        );
        let mut check = |ok: bool, what: String| {
            if !ok {
                failures.push(format!("{name}: {what}"));
            }
        };
        check(
            st.totals.paths == stats.strokes,
            format!(
                "vpype counts {} paths, --stats {} strokes",
                st.totals.paths, stats.strokes
            ),
        );
        check(
            stats.lifts == stats.strokes,
            format!(
                "--stats: {} lifts for {} strokes",
                stats.lifts, stats.strokes
            ),
        );
        // --stats prints one decimal: allow its rounding on top of 0.5 %.
        check(
            (st.totals.length_mm - stats.inked).abs() <= 0.005 * stats.inked + 0.05,
            format!(
                "vpype length {:.3} mm vs --stats inked {:.1} mm ({:.3} %)",
                st.totals.length_mm,
                stats.inked,
                100.0 * rel(st.totals.length_mm, stats.inked)
            ),
        );
        check(
            (vpype_travel - stats.travel).abs() <= 0.005 * stats.travel + 0.05,
            format!(
                "vpype pen-up + legs {vpype_travel:.3} mm vs --stats travel {:.1} mm",
                stats.travel
            ),
        );
        check(
            st.layer_count == layers && st.layers.len() == layers,
            format!("vpype sees {} layers, expected {layers}", st.layer_count),
        );
        let per_layer: Vec<usize> = mine.layers.iter().map(Vec::len).collect();
        let vpype_per_layer: Vec<usize> = st.layers.iter().map(|l| l.1.paths).collect();
        check(
            per_layer == vpype_per_layer,
            format!("paths per layer: SVG {per_layer:?}, vpype {vpype_per_layer:?}"),
        );
        let names: Vec<String> = (1..=layers).map(|i| i.to_string()).collect();
        let vpype_names: Vec<String> = st.layers.iter().map(|l| l.0.clone()).collect();
        check(
            names == vpype_names,
            format!("layer ids: expected {names:?}, vpype {vpype_names:?}"),
        );
        check(
            (st.page_mm.0 - page.0).abs() < 0.01 && (st.page_mm.1 - page.1).abs() < 0.01,
            format!("vpype page {:?} mm, expected {page:?}", st.page_mm),
        );
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

// ---------------------------------------------------------------------------------------
// hp2xx against rsvg-convert
// ---------------------------------------------------------------------------------------

/// Render resolution: 127 dpi is exactly 5 pixels per millimetre, so every page of whole
/// millimetres is a whole number of pixels in both renderers and 1 mm on the page is
/// 5 pixels in both.
const DPI: u32 = 127;
const PX_PER_MM_RENDER: f64 = DPI as f64 / 25.4;

/// How far (pixels, a square neighbourhood) a pixel of one render may be from an inked
/// pixel of the other: 1 px = 0.2 mm, less than the 0.3 mm pen.
const DILATE_PX: usize = 1;

/// The least fraction of inked pixels of each render that must be inked in the other.
const MIN_MATCH: f64 = 0.95;

/// A black-and-white image: `true` is ink.
struct Bitmap {
    w: usize,
    h: usize,
    ink: Vec<bool>,
}

impl Bitmap {
    fn at(&self, x: isize, y: isize) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.w
            && (y as usize) < self.h
            && self.ink[y as usize * self.w + x as usize]
    }

    fn count(&self) -> usize {
        self.ink.iter().filter(|&&b| b).count()
    }

    /// Every pixel within `r` (Chebyshev) of an inked pixel.
    fn dilate(&self, r: usize) -> Bitmap {
        let r = r as isize;
        let mut ink = vec![false; self.ink.len()];
        for y in 0..self.h as isize {
            for x in 0..self.w as isize {
                if self.at(x, y) {
                    for dy in -r..=r {
                        for dx in -r..=r {
                            let (u, v) = (x + dx, y + dy);
                            if u >= 0 && v >= 0 && (u as usize) < self.w && (v as usize) < self.h {
                                ink[v as usize * self.w + u as usize] = true;
                            }
                        }
                    }
                }
            }
        }
        Bitmap {
            w: self.w,
            h: self.h,
            ink,
        }
    }

    /// Centroid (pixel centres, x right, y down) of the ink.
    fn centroid(&self) -> (f64, f64) {
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
        for y in 0..self.h {
            for x in 0..self.w {
                if self.ink[y * self.w + x] {
                    sx += x as f64 + 0.5;
                    sy += y as f64 + 0.5;
                    n += 1.0;
                }
            }
        }
        assert!(n > 0.0, "no ink in the calibration render");
        (sx / n, sy / n)
    }

    /// The ink in the rectangle [x0, x1) × [y0, y1).
    fn crop(&self, x0: usize, y0: usize, x1: usize, y1: usize) -> Bitmap {
        let (w, h) = (x1 - x0, y1 - y0);
        let mut ink = vec![false; w * h];
        for y in 0..h {
            for x in 0..w {
                ink[y * w + x] = self.at((x0 + x) as isize, (y0 + y) as isize);
            }
        }
        Bitmap { w, h, ink }
    }
}

/// Skips whitespace and `#` comments of a Netpbm header, then reads a number.
fn pnm_number(data: &[u8], pos: &mut usize) -> usize {
    loop {
        while data[*pos].is_ascii_whitespace() {
            *pos += 1;
        }
        if data[*pos] == b'#' {
            while data[*pos] != b'\n' {
                *pos += 1;
            }
        } else {
            break;
        }
    }
    let start = *pos;
    while data[*pos].is_ascii_digit() {
        *pos += 1;
    }
    std::str::from_utf8(&data[start..*pos])
        .unwrap()
        .parse()
        .expect("a number in a Netpbm header")
}

/// Reads a binary PBM (`P4`, 1 = black) or PGM (`P5`, 8 bit, dark = ink below 50 %).
fn read_pnm(path: &Path) -> Bitmap {
    let data =
        std::fs::read(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let magic = &data[..2];
    let mut pos = 2;
    let w = pnm_number(&data, &mut pos);
    let h = pnm_number(&data, &mut pos);
    let ink = match magic {
        b"P4" => {
            pos += 1; // one whitespace byte before the raster
            let row = w.div_ceil(8);
            let raster = &data[pos..pos + row * h];
            (0..h)
                .flat_map(|y| (0..w).map(move |x| raster[y * row + x / 8] >> (7 - x % 8) & 1 == 1))
                .collect()
        }
        b"P5" => {
            let max = pnm_number(&data, &mut pos);
            assert_eq!(max, 255, "16-bit PGM");
            pos += 1;
            data[pos..pos + w * h].iter().map(|&v| v < 128).collect()
        }
        _ => panic!("{} is no binary PBM/PGM", path.display()),
    };
    Bitmap { w, h, ink }
}

/// PNG (any colour type, bit depth ≤ 16, not interlaced) to an 8-bit grey PGM, composited
/// on white, with python3's standard library only (zlib): no image crate is available and
/// nothing need be installed.
const PNG_TO_PGM: &str = r#"
import struct, sys, zlib
src, dst = sys.argv[1], sys.argv[2]
data = open(src, 'rb').read()
assert data[:8] == b'\x89PNG\r\n\x1a\n', 'not a PNG'
pos, idat, plte, trns = 8, [], b'', b''
while pos < len(data):
    n, kind = struct.unpack('>I4s', data[pos:pos + 8])
    body = data[pos + 8:pos + 8 + n]
    pos += 12 + n
    if kind == b'IHDR':
        w, h, depth, ctype, _, _, interlace = struct.unpack('>IIBBBBB', body)
    elif kind == b'PLTE': plte = body
    elif kind == b'tRNS': trns = body
    elif kind == b'IDAT': idat.append(body)
    elif kind == b'IEND': break
assert interlace == 0, 'interlaced PNG'
chans = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}[ctype]
bpp = max(1, chans * depth // 8)
stride = (w * chans * depth + 7) // 8
raw = zlib.decompress(b''.join(idat))
prev = bytearray(stride)
out = bytearray()
for y in range(h):
    f = raw[y * (stride + 1)]
    line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
    if f == 1:
        for i in range(bpp, stride): line[i] = (line[i] + line[i - bpp]) & 255
    elif f == 2:
        line = bytearray((a + b) & 255 for a, b in zip(line, prev))
    elif f == 3:
        for i in range(stride):
            a = line[i - bpp] if i >= bpp else 0
            line[i] = (line[i] + ((a + prev[i]) >> 1)) & 255
    elif f == 4:
        for i in range(stride):
            a = line[i - bpp] if i >= bpp else 0
            b = prev[i]
            c = prev[i - bpp] if i >= bpp else 0
            p = a + b - c
            pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
            line[i] = (line[i] + (a if pa <= pb and pa <= pc else (b if pb <= pc else c))) & 255
    else:
        assert f == 0, 'bad filter'
    prev = line
    if depth == 8: s = line
    elif depth == 16: s = line[0::2]
    else:
        per, mask = 8 // depth, (1 << depth) - 1
        s = bytearray((line[i // per] >> (8 - depth * (i % per + 1))) & mask for i in range(w * chans))
        if ctype == 0: s = bytearray(v * 255 // mask for v in s)
    if ctype == 3:
        lum = [(299 * plte[3 * i] + 587 * plte[3 * i + 1] + 114 * plte[3 * i + 2]) // 1000 for i in s]
        alpha = [trns[i] if i < len(trns) else 255 for i in s]
    elif ctype == 0: lum, alpha = s, [255] * w
    elif ctype == 4: lum, alpha = s[0::2], s[1::2]
    elif ctype == 2:
        lum = [(299 * r + 587 * g + 114 * b) // 1000 for r, g, b in zip(s[0::3], s[1::3], s[2::3])]
        alpha = [255] * w
    else:
        lum = [(299 * r + 587 * g + 114 * b) // 1000 for r, g, b in zip(s[0::4], s[1::4], s[2::4])]
        alpha = s[3::4]
    out += bytes((l * a + 255 * (255 - a)) // 255 for l, a in zip(lum, alpha))
open(dst, 'wb').write(b'P5\n%d %d\n255\n' % (w, h) + bytes(out))
"#;

/// hp2xx's bitmap of `hpgl`, the page `page_mm` given as the coordinate range, at DPI.
fn hp2xx_render(hpgl: &Path, page_mm: (f64, f64), out: &Path) -> Bitmap {
    let units = |mm: f64| format!("{}", (mm * 40.0).round() as i64);
    let (x1, y1) = (units(page_mm.0), units(page_mm.1));
    let dpi = DPI.to_string();
    run(
        "hp2xx",
        &[
            OsStr::new("-q"),
            OsStr::new("-m"),
            OsStr::new("pbm"),
            // True size (1 plotter unit = 0.025 mm) of the given range: the whole page.
            OsStr::new("-t"),
            OsStr::new("-x"),
            OsStr::new("0"),
            OsStr::new("-X"),
            OsStr::new(&x1),
            OsStr::new("-y"),
            OsStr::new("0"),
            OsStr::new("-Y"),
            OsStr::new(&y1),
            OsStr::new("-d"),
            OsStr::new(&dpi),
            // 0.3 mm pens 1 and 2, as horizon's default --pen-width.
            OsStr::new("-p"),
            OsStr::new("33"),
            OsStr::new("-f"),
            out.as_os_str(),
            hpgl.as_os_str(),
        ],
    );
    read_pnm(out)
}

/// Overlap of two renders of the same page, aligned: the fraction of `a`'s ink within
/// `DILATE_PX` of `b`'s ink, and the other way round.
fn overlap(a: &Bitmap, b: &Bitmap) -> (f64, f64) {
    assert_eq!((a.w, a.h), (b.w, b.h));
    let (da, db) = (a.dilate(DILATE_PX), b.dilate(DILATE_PX));
    let hit = |x: &Bitmap, dy: &Bitmap| -> f64 {
        let n = x.count();
        let m = x.ink.iter().zip(&dy.ink).filter(|(&p, &q)| p && q).count();
        m as f64 / n.max(1) as f64
    };
    (hit(a, &db), hit(b, &da))
}

#[test]
fn hp2xx_render_of_the_hpgl_matches_the_svg() {
    if !have(
        "hp2xx_render_of_the_hpgl_matches_the_svg",
        &["hp2xx", "rsvg-convert", "python3"],
    ) {
        return;
    }
    let dir = Scratch::new("hp2xx");
    let script = dir.join("png2pgm.py");
    std::fs::write(&script, PNG_TO_PGM).unwrap();
    // (name, horizon arguments, page mm)
    let scenes: [(&str, &[&str], (f64, f64)); 2] = [
        ("wireframe-a4", &["sin(x)*cos(z)"], (210.0, 297.0)),
        (
            "bump-a5-landscape-dashed-hp7550",
            &[
                "exp(-(x^2+z^2))",
                "--x-range",
                "-2:2",
                "--z-range",
                "-2:2",
                "--grid",
                "30",
                "--view",
                "40,25",
                "--hidden",
                "dashed",
                "--page",
                "A5",
                "--landscape",
                "--device",
                "hp7550",
                "--speed",
                "20",
            ],
            (210.0, 148.0),
        ),
    ];
    let mut failures = Vec::new();
    for (name, args, page) in scenes {
        let svg = dir.join(&format!("{name}.svg"));
        let hpgl = dir.join(&format!("{name}.hpgl"));
        horizon(args, &svg);
        horizon(args, &hpgl);

        // The SVG: rsvg-convert at DPI on both axes maps the page (width/height in mm,
        // viewBox in mm) onto exactly page × 5 pixels, page (0,0) at the top-left corner
        // of pixel (0,0); white behind, so the PNG is opaque.
        let png = dir.join(&format!("{name}.png"));
        let dpi = DPI.to_string();
        run(
            "rsvg-convert",
            &[
                OsStr::new("-d"),
                OsStr::new(&dpi),
                OsStr::new("-p"),
                OsStr::new(&dpi),
                OsStr::new("-b"),
                OsStr::new("white"),
                OsStr::new("-o"),
                png.as_os_str(),
                svg.as_os_str(),
            ],
        );
        let pgm = dir.join(&format!("{name}.pgm"));
        run(
            "python3",
            &[script.as_os_str(), png.as_os_str(), pgm.as_os_str()],
        );
        let s = read_pnm(&pgm);
        let (pw, ph) = (
            (page.0 * PX_PER_MM_RENDER).round() as usize,
            (page.1 * PX_PER_MM_RENDER).round() as usize,
        );
        assert_eq!((s.w, s.h), (pw, ph), "{name}: rsvg-convert's image size");

        // The HPGL: hp2xx with -t draws at true size (40 units per mm) and with the
        // coordinate range preset to the page (-x 0 -X W·40 -y 0 -Y H·40), so 1 mm is
        // 5 pixels here too and the plotter's origin (bottom left, y up) is the page's
        // bottom-left corner. hp2xx adds a few pixels of border around that range (how
        // many depends on the pen width), so where the page lies in its bitmap is
        // measured, not assumed: a calibration file with the same range and options holds
        // one dot at each of two opposite page corners, and their centroids give the
        // offset (and confirm the scale) of hp2xx's bitmap against rsvg's.
        let (ux, uy) = (
            (page.0 * 40.0).round() as i64,
            (page.1 * 40.0).round() as i64,
        );
        let cal_top_left = dir.join(&format!("{name}-cal1.hpgl"));
        let cal_bottom_right = dir.join(&format!("{name}-cal2.hpgl"));
        std::fs::write(&cal_top_left, format!("IN;SP1;PU0,{uy};PD1,{uy};PU;SP0;\n")).unwrap();
        std::fs::write(
            &cal_bottom_right,
            format!("IN;SP1;PU{ux},0;PD{},0;PU;SP0;\n", ux - 1),
        )
        .unwrap();
        let c1 = hp2xx_render(&cal_top_left, page, &dir.join(&format!("{name}-cal1.pbm")));
        let c2 = hp2xx_render(
            &cal_bottom_right,
            page,
            &dir.join(&format!("{name}-cal2.pbm")),
        );
        let h = hp2xx_render(&hpgl, page, &dir.join(&format!("{name}.pbm")));
        assert_eq!((c1.w, c1.h), (h.w, h.h), "{name}: calibration size");
        assert_eq!((c2.w, c2.h), (h.w, h.h), "{name}: calibration size");
        // A dot at page point p lies at p·5 in rsvg's continuous pixel coordinates.
        let (a, b) = (c1.centroid(), c2.centroid());
        let off1 = (a.0, a.1);
        let off2 = (
            b.0 - page.0 * PX_PER_MM_RENDER,
            b.1 - page.1 * PX_PER_MM_RENDER,
        );
        assert!(
            (off1.0 - off2.0).abs() <= 1.0 && (off1.1 - off2.1).abs() <= 1.0,
            "{name}: hp2xx's scale is not 5 px/mm: page corners at {a:?} and {b:?} in a {}x{} bitmap",
            h.w,
            h.h
        );
        let ox = ((off1.0 + off2.0) / 2.0).round() as usize;
        let oy = ((off1.1 + off2.1) / 2.0).round() as usize;
        // hp2xx's pixels of the page, pixel for pixel with rsvg's.
        let hp = h.crop(ox, oy, ox + pw, oy + ph);
        let lost = h.count() - hp.count();
        let (svg_in_hpgl, hpgl_in_svg) = overlap(&s, &hp);
        println!(
            "hp2xx {name}: page {}x{} px, hp2xx bitmap {}x{} with the page at +{ox},+{oy}; \
             inked px: svg {}, hpgl {} ({lost} outside the page); \
             svg ink in hpgl {:.4}, hpgl ink in svg {:.4} (within {DILATE_PX} px)",
            pw,
            ph,
            h.w,
            h.h,
            s.count(),
            hp.count(),
            svg_in_hpgl,
            hpgl_in_svg
        );
        if s.count() < 1000 || hp.count() < 1000 {
            failures.push(format!(
                "{name}: too little ink (svg {}, hpgl {})",
                s.count(),
                hp.count()
            ));
        }
        if svg_in_hpgl < MIN_MATCH || hpgl_in_svg < MIN_MATCH || lost > 0 {
            failures.push(format!(
                "{name}: svg ink in hpgl {svg_in_hpgl:.4}, hpgl ink in svg {hpgl_in_svg:.4} \
                 (need {MIN_MATCH}), hpgl ink outside the page {lost} px"
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

// ---------------------------------------------------------------------------------------
// gnuplot hidden3d: pen-up travel
// ---------------------------------------------------------------------------------------

/// The subpaths of gnuplot's SVG plot: every `<path d='…'>` after the plot's group
/// `gnuplot_plot_1` (the ones before are point-symbol definitions), each `M` starting a
/// new subpath. gnuplot writes absolute `M x,y L x,y …`; anything else fails the test.
fn gnuplot_subpaths(svg: &str) -> Vec<Vec<(f64, f64)>> {
    let start = svg
        .find("id=\"gnuplot_plot_1\"")
        .expect("no gnuplot_plot_1 group in gnuplot's SVG");
    let mut subs: Vec<Vec<(f64, f64)>> = Vec::new();
    for tag in svg[start..].split("<path").skip(1) {
        let tag = &tag[..tag.find('>').unwrap_or(tag.len())];
        let Some(i) = tag.find(" d='") else { continue };
        let d = &tag[i + 4..];
        let d = &d[..d.find('\'').expect("unterminated d")];
        let mut nums: Vec<f64> = Vec::new();
        let mut cmd = ' ';
        let flush = |cmd: char, nums: &mut Vec<f64>, subs: &mut Vec<Vec<(f64, f64)>>| {
            assert!(nums.len().is_multiple_of(2), "odd coordinates in `{d}`");
            for (k, p) in nums.chunks(2).enumerate() {
                let p = (p[0], p[1]);
                match cmd {
                    'M' if k == 0 => subs.push(vec![p]),
                    'M' | 'L' => subs.last_mut().expect("L before M").push(p),
                    _ => panic!("unexpected path command `{cmd}` in `{d}`"),
                }
            }
            nums.clear();
        };
        for tok in d.split([' ', ',']).filter(|t| !t.is_empty()) {
            let (head, rest) = match tok.chars().next().unwrap() {
                c if c.is_ascii_alphabetic() => (Some(c), &tok[1..]),
                _ => (None, tok),
            };
            if let Some(c) = head {
                flush(cmd, &mut nums, &mut subs);
                cmd = c;
            }
            if !rest.is_empty() {
                nums.push(
                    rest.parse()
                        .unwrap_or_else(|_| panic!("bad number `{rest}`")),
                );
            }
        }
        flush(cmd, &mut nums, &mut subs);
    }
    subs
}

/// Inked length and pen-up travel (end of each subpath to the start of the next) of
/// `subs`, in their own units.
fn inked_and_travel(subs: &[Vec<(f64, f64)>]) -> (f64, f64) {
    let inked = subs
        .iter()
        .flat_map(|s| s.windows(2).map(|w| dist(w[0], w[1])))
        .sum();
    let travel = subs
        .windows(2)
        .map(|w| dist(*w[0].last().unwrap(), w[1][0]))
        .sum();
    (inked, travel)
}

#[test]
fn pen_up_travel_is_a_small_fraction_of_gnuplot_hidden3d() {
    if !have(
        "pen_up_travel_is_a_small_fraction_of_gnuplot_hidden3d",
        &["gnuplot"],
    ) {
        return;
    }
    let dir = Scratch::new("gnuplot");
    // (name, horizon expression, gnuplot expression, range, grid). horizon's view 30,30
    // (azimuth 30 from the -z side, elevation 30) is gnuplot's `set view 60,330` (gnuplot's
    // 60,30 is its mirror image, which has the same lengths); gnuplot's y is horizon's z.
    // Both sample the same N×N grid: horizon --grid N, gnuplot isosamples and samples N.
    let scenes = [
        ("wave", "sin(x)*cos(z)", "sin(x)*cos(y)", 3.0, 40),
        ("bump", "exp(-(x^2+z^2))", "exp(-(x**2+y**2))", 2.0, 30),
    ];
    let mut failures = Vec::new();
    for (name, hexpr, gexpr, r, n) in scenes {
        let svg = dir.join(&format!("{name}-horizon.svg"));
        let range = format!("{}:{}", -r, r);
        let grid = n.to_string();
        let stats = horizon(
            &[
                hexpr,
                "--x-range",
                &range,
                "--z-range",
                &range,
                "--grid",
                &grid,
                "--view",
                "30,30",
            ],
            &svg,
        );
        let gsvg = dir.join(&format!("{name}-gnuplot.svg"));
        let script = format!(
            "set terminal svg size 800,600\n\
             set output '{}'\n\
             set hidden3d\n\
             set isosamples {n},{n}\n\
             set samples {n},{n}\n\
             set view 60,330\n\
             unset border\n\
             unset tics\n\
             unset key\n\
             splot [{}:{}][{}:{}] {gexpr} w l notitle\n\
             unset output\n",
            gsvg.display(),
            -r,
            r,
            -r,
            r
        );
        let gp = dir.join(&format!("{name}.gp"));
        std::fs::write(&gp, script).unwrap();
        run("gnuplot", &[gp.as_os_str()]);
        let subs = gnuplot_subpaths(&std::fs::read_to_string(&gsvg).unwrap());
        let (g_inked, g_travel) = inked_and_travel(&subs);
        assert!(g_inked > 0.0, "{name}: gnuplot drew nothing");
        let g_ratio = g_travel / g_inked;
        let h_ratio = stats.travel / stats.inked;
        println!(
            "gnuplot {name} ({n}x{n}): horizon strokes {}, travel {:.1} mm / inked {:.1} mm = {:.4}; \
             gnuplot subpaths {}, travel {:.0} px / inked {:.0} px = {:.4}; horizon/gnuplot = {:.2} %",
            stats.strokes,
            stats.travel,
            stats.inked,
            h_ratio,
            subs.len(),
            g_travel,
            g_inked,
            g_ratio,
            100.0 * h_ratio / g_ratio
        );
        if h_ratio > 0.05 * g_ratio {
            failures.push(format!(
                "{name}: horizon travel/inked {h_ratio:.4} > 5 % of gnuplot's {g_ratio:.4}"
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
